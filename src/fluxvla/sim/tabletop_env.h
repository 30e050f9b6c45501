// TabletopEnv: the Env of a TabletopTask (tabletop_task.h) — reset's initial-state sampling and
// domain randomization, the arm controller, goal predicates, the moving fixture — and its
// scripted expert (tabletop_expert.cc). Internal to fluxvla::sim; users see Task / Env / Expert.
#pragma once

#include <array>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "fluxvla/sim/arm_controller.h"
#include "fluxvla/sim/env.h"
#include "fluxvla/sim/predicates.h"
#include "fluxvla/sim/tabletop_task.h"

namespace fluxvla::sim {

// The gripper pointing down with its fingers closing along world y (hand y = world y).
std::array<double, 4> grip_down_quat(double yaw);

class TabletopEnv final : public Env {
 public:
  TabletopEnv(const TabletopTaskOptions& task, TaskInfo info, ModelPtr model, const EnvOptions& options);

  void reset(uint64_t seed) override;
  bool success() const override;
  std::unique_ptr<Expert> make_expert(const ExpertOptions& options) const override;

  const TabletopTaskOptions& task() const { return task_; }
  ArmController& controller() { return controller_; }
  const ArmController& controller() const { return controller_; }
  // Body id of a named object or fixture (throws naming it).
  int body(const std::string& name) const;
  // World pose of a body and its yaw about z.
  std::array<double, 3> body_pos(int body) const;
  double body_yaw(int body) const;
  // Top of a part above its body origin: objects' half height, fixtures' top surface (m).
  double top_height(const std::string& name) const;
  // Resting half height of an object (its centre above what it stands on).
  double half_height(const std::string& object) const;
  bool is_fixture(const std::string& name) const;
  const TaskFixtureSpec* fixture(const std::string& name) const;
  const TaskObjectSpec* object(const std::string& name) const;
  // The drawer's handle site and slide joint (open_drawer steps).
  int drawer_handle_site(const std::string& drawer) const;
  int drawer_slide_joint(const std::string& drawer) const;

 protected:
  void apply_action(const double* action) override;
  void before_substep() override;
  void write_state(float* state) const override;
  void write_joint_state(float* joints) const override;
  double staged_reward() const override;

 private:
  void place_parts(Rng* rng);
  void randomize_appearance(Rng* rng);

  TabletopTaskOptions task_;
  ArmController controller_;
  std::vector<BoundPredicate> goal_;
  std::vector<double> initial_z_;
  // Defaults restored before each episode's randomization.
  std::vector<float> base_geom_rgba_, base_light_diffuse_;
  std::vector<double> base_cam_pos_, base_body_mass_, base_body_inertia_, base_geom_friction_;
  // Moving fixture drives: actuator id, axis amplitude, period, phase.
  struct Drive {
    int actuator = -1;
    double amplitude = 0, period_s = 1, phase = 0;
  };
  std::vector<Drive> drives_;
  double substep_time_ = 0;
};

}  // namespace fluxvla::sim
