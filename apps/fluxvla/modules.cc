#include "modules.h"

#include "fluxvla/data/data.h"
#include "fluxvla/runtime/runtime.h"

namespace fluxvla::app {

void register_all_modules(Registry* registry) {
  // One call per layer that registers components, sorted by module name. Layers without
  // registered types (io: used directly by the CLI) have no entry.
  register_data(*registry);
  register_runtime(*registry);
}

}  // namespace fluxvla::app
