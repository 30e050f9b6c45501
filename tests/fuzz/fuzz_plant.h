// Planted bugs for the fuzz harnesses' self-test (tests/fuzz/run_fuzz.sh --self-test): with
// FLUXVLA_FUZZ_PLANT=leak a target leaks one allocation per input, with
// FLUXVLA_FUZZ_PLANT=foreign_exception it throws a std::runtime_error (not a fluxvla::Error) out of
// the call under test. The self-test fails unless libFuzzer reports each, so a harness change that
// hides leaks or escaped exceptions (e.g. exiting with CTest's skip code) cannot pass unnoticed.
#pragma once

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <stdexcept>

namespace fluxvla::fuzz {

enum class Plant { kNone, kLeak, kForeignException };

inline Plant plant_from_env() {
  const char* text = std::getenv("FLUXVLA_FUZZ_PLANT");
  if (text == nullptr || *text == '\0') return Plant::kNone;
  if (std::strcmp(text, "leak") == 0) return Plant::kLeak;
  if (std::strcmp(text, "foreign_exception") == 0) return Plant::kForeignException;
  std::fprintf(stderr, "FLUXVLA_FUZZ_PLANT='%s': expected leak or foreign_exception\n", text);
  std::abort();
}

// Written then cleared so that the allocation is unreachable (a leak LeakSanitizer reports) and the
// compiler cannot drop it.
inline void* volatile leak_sink = nullptr;

// Call once per input, outside the target's try block for the leak, inside it for the exception.
inline void plant_leak(Plant plant) {
  if (plant != Plant::kLeak) return;
  leak_sink = new char[64];
  leak_sink = nullptr;
}
inline void plant_exception(Plant plant) {
  if (plant == Plant::kForeignException) throw std::runtime_error("planted foreign exception");
}

}  // namespace fluxvla::fuzz
