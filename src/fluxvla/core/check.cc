#include "fluxvla/core/check.h"

namespace fluxvla::internal {

void demand_failed(const char* condition, const char* file, int line) {
  std::fprintf(stderr, "fluxvla: internal invariant failed: %s at %s:%d\n", condition, file, line);
  std::fflush(stderr);
  std::abort();
}

}  // namespace fluxvla::internal
