#include "modules.h"

#include "fluxvla/data/data.h"
#include "fluxvla/runtime/runtime.h"
#include "fluxvla/sim/sim.h"
#ifdef FLUXVLA_WITH_TORCH
#include "fluxvla/eval/evaluator.h"
#include "fluxvla/models/vla.h"
#include "fluxvla/train/trainer.h"
#endif

namespace fluxvla::app {

void register_all_modules(Registry* registry) {
  // One call per layer that registers components, sorted by module name. Layers without
  // registered types (io: used directly by the CLI) have no entry.
  register_data(*registry);
#ifdef FLUXVLA_WITH_TORCH
  eval::register_eval(*registry);
  models::register_models(*registry);
#endif
  register_runtime(*registry);
  sim::register_sim(*registry);
#ifdef FLUXVLA_WITH_TORCH
  train::register_train(*registry);
#endif
}

}  // namespace fluxvla::app
