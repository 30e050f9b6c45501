// Helpers shared by the sim tests: a registry with the sim layer, tasks from YAML text or from the
// shipped configs, and a rollout of an env's expert.
#pragma once

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "fluxvla/core/config_io.h"
#include "fluxvla/core/registry.h"
#include "fluxvla/sim/datagen.h"
#include "fluxvla/sim/env.h"
#include "fluxvla/sim/sim.h"
#include "test_support.h"

namespace fluxvla::sim::testing {

inline const Registry& sim_registry() {
  static const Registry* r = [] {
    auto* reg = new Registry();
    register_sim(*reg);
    return reg;
  }();
  return *r;
}

inline std::unique_ptr<Task> task_from_yaml(const std::string& yaml) {
  return sim_registry().build<Task>(parse_yaml(yaml, "task.yaml"), "task");
}

inline std::filesystem::path shipped_task(const std::string& name) {
  return fluxvla::testing::source_path("configs/sim/tasks/" + name + ".yaml");
}

inline std::unique_ptr<Task> shipped(const std::string& name) {
  return load_task(sim_registry(), shipped_task(name));
}

inline std::vector<std::string> shipped_task_names() {
  std::vector<std::string> names;
  for (const auto& e :
       std::filesystem::directory_iterator(fluxvla::testing::source_path("configs/sim/tasks")))
    if (e.path().extension() == ".yaml") names.push_back(e.path().stem().string());
  std::sort(names.begin(), names.end());
  return names;
}

// State only: no GL context.
inline EnvOptions no_cameras() {
  EnvOptions o;
  o.cameras = std::vector<std::string>{};
  return o;
}

// A small table-top scene with one of each part for predicate and physics tests.
inline const char* kPartsTask = R"(
type: TabletopTask
name: parts
instructions: [test]
horizon: 50
regions:
  cube: {x: [-0.05, -0.05], y: [0.08, 0.08]}
  plate: {x: [-0.05, -0.05], y: [0.22, 0.22]}
  bin: {x: [-0.1, -0.1], y: [-0.2, -0.2]}
  drawer: {x: [0.3, 0.3], y: [0.0, 0.0]}
objects:
  - {name: cube, shape: box, size: [0.02, 0.02, 0.02], region: cube, yaw: [0, 0]}
fixtures:
  - {name: plate, kind: plate, size: [0.08, 0.012, 0], region: plate}
  - {name: bin, kind: bin, size: [0.07, 0.07, 0.05], region: bin}
  - {name: drawer, kind: drawer, size: [0.1, 0.12, 0.06], region: drawer}
goal:
  - {predicate: On, object: cube, target: plate}
expert:
  - {kind: pick_place, object: cube, target: plate}
)";

}  // namespace fluxvla::sim::testing
