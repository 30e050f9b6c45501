// The application's module table: every layer linked into `fluxvla` registers its components
// here, explicitly and in one place (DESIGN.md section 4).
#pragma once

#include "fluxvla/core/registry.h"

namespace fluxvla::app {

// Calls register_<module>(registry) for every module this binary links.
void register_all_modules(Registry* registry);

}  // namespace fluxvla::app
