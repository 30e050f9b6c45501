#include "modules.h"

namespace fluxvla::app {

void register_all_modules(Registry* registry) {
  // Layers add their register_<module>(registry) call here as they land (sorted by module name).
  // The foundation ships the registry mechanism and the standard categories only; no component
  // types exist yet, so `fluxvla registry` lists empty categories.
  (void)registry;
}

}  // namespace fluxvla::app
