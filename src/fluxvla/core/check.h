// Three check tiers (STYLE.md 10):
//   FLUXVLA_ASSERT(cond)            debug builds only; for cheap-to-state internal assumptions.
//   FLUXVLA_DEMAND(cond)            always on; our own invariant broke: prints and aborts.
//   FLUXVLA_THROW_UNLESS(cond, Type, fmt, args...)
//                                   always on; the caller's error: throws Type with the message.
#pragma once

#include <cstdio>
#include <cstdlib>

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::internal {
[[noreturn]] void demand_failed(const char* condition, const char* file, int line);
}  // namespace fluxvla::internal

#define FLUXVLA_DEMAND(cond)                                                    \
  do {                                                                          \
    if (!(cond)) ::fluxvla::internal::demand_failed(#cond, __FILE__, __LINE__); \
  } while (0)

#ifdef NDEBUG
#define FLUXVLA_ASSERT(cond) \
  do {                       \
  } while (0)
#else
#define FLUXVLA_ASSERT(cond) FLUXVLA_DEMAND(cond)
#endif

#define FLUXVLA_THROW_UNLESS(cond, ErrorType, ...)          \
  do {                                                      \
    if (!(cond)) throw ErrorType(fmt::format(__VA_ARGS__)); \
  } while (0)
