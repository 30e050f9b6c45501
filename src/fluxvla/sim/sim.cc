#include "fluxvla/sim/sim.h"

#include "fluxvla/core/registry.h"
#include "fluxvla/sim/aloha_task.h"
#include "fluxvla/sim/env.h"
#include "fluxvla/sim/tabletop_task.h"

namespace fluxvla::sim {

void register_sim(Registry& registry) {
  registry.declare_category<Task>(
      "Simulated tasks: a MuJoCo scene, its initial-state distribution, language, goal predicates, horizon "
      "and scripted expert.",
      "sim");
  registry.add<Task, AlohaTask>(
      "AlohaTask",
      "gym-aloha's bimanual ViperX scenes (transfer_cube, insertion) loaded from its published MJCF, with "
      "ALOHA's 14-D joint actions at 50 Hz and a bimanual scripted expert.");
  registry.add<Task, TabletopTask>(
      "TabletopTask",
      "Single-arm table-top task (Panda-kinematics arm, objects and fixtures in named regions, goal "
      "predicates, waypoint expert).");
}

}  // namespace fluxvla::sim
