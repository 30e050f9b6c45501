// The data layer's module registration: dataset sources, transforms, collators, tokenizers.
// No libtorch.
#pragma once

#include "fluxvla/core/registry.h"

namespace fluxvla {

void register_data(Registry& registry);

}  // namespace fluxvla
