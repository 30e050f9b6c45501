#include "fluxvla/core/version.h"

#include <fmt/format.h>

#ifndef FLUXVLA_VERSION
#error "FLUXVLA_VERSION must be defined by the build"
#endif
#ifndef FLUXVLA_BUILD_TYPE
#define FLUXVLA_BUILD_TYPE "unknown"
#endif

namespace fluxvla {

const char* engine_version() { return FLUXVLA_VERSION; }

std::string engine_version_long() {
#if defined(__clang__)
  const std::string compiler =
      fmt::format("clang {}.{}.{}", __clang_major__, __clang_minor__, __clang_patchlevel__);
#elif defined(__GNUC__)
  const std::string compiler = fmt::format("g++ {}.{}.{}", __GNUC__, __GNUC_MINOR__, __GNUC_PATCHLEVEL__);
#else
  const std::string compiler = "unknown compiler";
#endif
  return fmt::format("fluxvla {} ({}, {}, C++{})", FLUXVLA_VERSION, FLUXVLA_BUILD_TYPE, compiler,
                     __cplusplus / 100 % 100);
}

}  // namespace fluxvla
