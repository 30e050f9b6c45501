// The runtime layer's module registration (post-processing today; runner, operators and RTC
// register here as they land). No libtorch.
#pragma once

#include "fluxvla/core/registry.h"

namespace fluxvla {

void register_runtime(Registry& registry);

}  // namespace fluxvla
