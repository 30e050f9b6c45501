// The sim layer's registration: the Task category and its types (TabletopTask, ...).
#pragma once

namespace fluxvla {
class Registry;
}

namespace fluxvla::sim {

void register_sim(Registry& registry);

}  // namespace fluxvla::sim
