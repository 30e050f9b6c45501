// Registration of the post-processing module: the PostProcessor category and its backends
// JointMpc and JerkLimitedFilter (DESIGN.md section 4: explicit, sorted table).
#pragma once

#include "fluxvla/core/registry.h"

namespace fluxvla::postprocess {

void register_postprocess(Registry& registry);

}  // namespace fluxvla::postprocess
