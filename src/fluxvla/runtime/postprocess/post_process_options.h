// Options shared by every joint-wise post-processor (JointMpc, JerkLimitedFilter).
//
// The backend is the component's `type:`; these fields are the rest of the config block:
//   inference:
//     postprocess:
//       type: JointMpc             # or JerkLimitedFilter
//       mode: tracking             # tracking | settle
//       joint_indices: [0, 1, 2, 3, 4, 5]   # continuous channels; the others pass through
//       stitch_steps: 5
//       max_velocity: [5.0]        # one value for every joint, or one per joint (rad/s)
//       max_acceleration: [20.0]   # rad/s^2
//       max_jerk: [20.0]           # rad/s^3
// The fields are listed once, in visit_common(), which each backend's Options::visit calls.
// validate_common() checks what needs no layout; check_layout() what needs the action layout
// (index range, stitch length vs horizon, per-joint list lengths), at construction.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "fluxvla/core/options.h"
#include "fluxvla/runtime/postprocess/jerk_profile.h"
#include "fluxvla/runtime/postprocess/post_process_report.h"

namespace fluxvla::postprocess {

enum class ExecutionMode { kTracking, kSettle };

}  // namespace fluxvla::postprocess

namespace fluxvla {
template <>
struct EnumTraits<postprocess::ExecutionMode> {
  static std::vector<std::pair<postprocess::ExecutionMode, std::string_view>> names() {
    return {{postprocess::ExecutionMode::kTracking, "tracking"},
            {postprocess::ExecutionMode::kSettle, "settle"}};
  }
};
template <>
struct EnumTraits<postprocess::FallbackKind> {
  static std::vector<std::pair<postprocess::FallbackKind, std::string_view>> names() {
    return {{postprocess::FallbackKind::kClampedReference, "clamped_reference"},
            {postprocess::FallbackKind::kHold, "hold"}};
  }
};
}  // namespace fluxvla

namespace fluxvla::postprocess {

struct CommonPostProcessOptions {
  ExecutionMode mode = ExecutionMode::kTracking;
  std::vector<int64_t> joint_indices;  // empty = every channel is continuous
  int64_t stitch_steps = 0;
  // One value for every joint by default, from KinematicLimits (the one copy of these defaults).
  std::vector<double> max_velocity = {KinematicLimits{}.max_velocity};
  std::vector<double> max_acceleration = {KinematicLimits{}.max_acceleration};
  std::vector<double> max_jerk = {KinematicLimits{}.max_jerk};
  FallbackKind fallback = FallbackKind::kClampedReference;
  int64_t num_threads = 1;
  double limit_tolerance = 1e-6;

  template <class V>
  void visit_common(V& v) {
    v.field("mode", &mode,
            "tracking: follow the rolling reference; settle: come to rest at the last reference.");
    v.field("joint_indices", &joint_indices,
            "Action channels that are continuous joints (empty = all). Other channels (grippers) pass "
            "through untouched.");
    v.field("stitch_steps", &stitch_steps,
            "S > 0: copy the previous processed trajectory at the new chunk's first S timestamps and "
            "start the solve from its state there (0 = off). Must be < horizon.");
    v.field("max_velocity", &max_velocity,
            "Velocity limit per joint (one value = all joints), units/s, > 0.");
    v.field("max_acceleration", &max_acceleration, "Acceleration limit per joint, units/s^2, > 0.");
    v.field("max_jerk", &max_jerk, "Jerk limit per joint, units/s^3, > 0.");
    v.field("fallback", &fallback,
            "What a joint gets when its backend fails (reported per joint): clamped_reference (the reference "
            "through the jerk-limited generator) or hold (brake to rest in place).");
    v.field("num_threads", &num_threads, "Threads over joints, including the caller (1 = serial).");
    v.field("limit_tolerance", &limit_tolerance,
            "Relative tolerance of the output limit verification (a ratio |x|/limit above 1 + tol counts "
            "as a violation).");
  }
  // Throws ConfigError("<key>...: why") for values that are wrong whatever the layout.
  void validate_common() const;
  // Throws ConfigError("<path>.<key>...: why") for values that do not fit the action layout.
  void check_layout(const std::string& path, int64_t horizon, int64_t action_dim) const;
  // Continuous channels in order (joint_indices, or 0..action_dim-1).
  std::vector<int64_t> channels(int64_t action_dim) const;
  // Limits of joint `slot` (position in channels()).
  KinematicLimits limits(size_t slot) const;
};

}  // namespace fluxvla::postprocess
