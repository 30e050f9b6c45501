// Policy: what the runtime calls to turn an observation into an action chunk (DESIGN.md
// section 8). Two implementations: the local policy (an exported artifact run in process,
// eval/closed_loop.h ClosedLoopPolicy, links libtorch) and the remote policy (the serving
// client). This header does not depend on libtorch, so a robot-side binary can hold a Policy.
//
// predict(observation, request): `observation` holds one time step in robot units (cameras
// uint8 [H, W, 3] as observation.images.<name>, observation.state float32 [D_s], task, any
// other keys the policy reads). The answer is the next H actions in robot space (float32
// [H, D], row 0 is the action for the observation's time) plus the same chunk in the model's
// own (normalized) space, which the runner keeps as the RTC context of the next request.
// RTC: request.rtc.route != kNone asks the policy to continue `rtc.prefix` (model space,
// aligned so that row i is planned for this chunk's row i); a policy that cannot honour a
// route says so in info().rtc and the runner refuses the combination at construction.
// Thread-safety: a Policy is called by one thread at a time (the runner's inference thread).
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "fluxvla/core/sample.h"

namespace fluxvla::runtime {

// How the previous chunk shapes the next one (Real-Time Chunking, seed section 3.7).
enum class RtcRoute {
  kNone,            // independent chunks
  kPrefix,          // hard prefix mask (inpainting) on any prefix-capable policy
  kTrainingTime,    // the same prefix conditioning, on a policy trained with simulated delays
  kGuidanceVjp,     // test-time guidance through the denoiser's vector-Jacobian product
  kGuidanceDirect,  // test-time guidance, error fed back directly
};
const char* to_string(RtcRoute route);
// "none" | "prefix" | "training_time" | "guidance_vjp" | "guidance_direct"; InvalidArgument
// listing the names otherwise.
RtcRoute parse_rtc_route(std::string_view name);

// Per-position guidance weight schedules (models' GuidanceSchedule).
enum class RtcSchedule { kExp, kLinear, kOnes, kZeros };
const char* to_string(RtcSchedule schedule);
RtcSchedule parse_rtc_schedule(std::string_view name);

// What a policy can honour.
struct RtcCapabilities {
  bool prefix = false;            // kPrefix (and kTrainingTime when trained_max_delay > 1)
  bool guidance = false;          // kGuidanceVjp and kGuidanceDirect
  int64_t trained_max_delay = 0;  // training-time RTC: delays drawn in [0, D) (0: not trained so)
  bool supports(RtcRoute route) const;
  // Why `route` is refused ("" when supported), for errors at construction.
  std::string refusal(RtcRoute route) const;
};

struct PolicyInfo {
  std::string name;                  // artifact directory, endpoint, "expert:lift_cube", ...
  int64_t action_horizon = 0;        // H
  int64_t action_dim = 0;            // D, robot space
  int64_t model_action_dim = 0;      // D_m, the model space of PolicyOutput::model_actions
  double fps = 0;                    // control rate the policy was trained at (actions per second)
  std::vector<std::string> cameras;  // observation camera names it reads ("agentview", ...)
  RtcCapabilities rtc;
};

struct RtcInputs {
  RtcRoute route = RtcRoute::kNone;
  Array prefix;               // float32 [H, D_m], model space; rows >= remaining repeat the last
  int64_t prefix_length = 0;  // d: rows already committed (clamped to what remains)
  RtcSchedule schedule = RtcSchedule::kExp;
  double max_guidance_weight = 5.0;
};

struct PolicyRequest {
  uint64_t noise_seed = 0;  // the chunk's sampling noise
  RtcInputs rtc;
};

// Seconds spent inside the policy, by stage (0 where a policy does not split them).
struct PolicyTiming {
  double preprocess_s = 0;   // online transforms, collation
  double model_s = 0;        // model inference (remote: server-side inference)
  double denormalize_s = 0;  // inverse transforms
  double transport_s = 0;    // remote: serialize + network + deserialize
};

struct PolicyOutput {
  Array actions;        // float32 [H, D] robot space; empty: the policy gave up
  Array model_actions;  // float32 [H, D_m] model space (empty when the policy has none)
  PolicyTiming timing;
};

class Policy {
 public:
  virtual ~Policy() = default;
  virtual const PolicyInfo& info() const = 0;
  // A new episode: temporal state (observation history) cleared.
  virtual void reset() = 0;
  virtual PolicyOutput predict(const Sample& observation, const PolicyRequest& request) = 0;
};

}  // namespace fluxvla::runtime
