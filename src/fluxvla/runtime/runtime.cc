#include "fluxvla/runtime/runtime.h"

#include "fluxvla/runtime/postprocess/postprocess.h"

namespace fluxvla {

void register_runtime(Registry& registry) { postprocess::register_postprocess(registry); }

}  // namespace fluxvla
