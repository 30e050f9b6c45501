// PostProcessor: the registry category of trajectory post-processing (DESIGN.md section 8, seed
// section 3.8). It sits between action denormalization and command execution.
//
// Contract: process() receives a timestamped robot-space trajectory (positions [H, D], optional
// velocities / accelerations, start time, period) and writes a trajectory with the same layout,
// horizon, start time and period, with velocities and accelerations filled in. Only the
// configured continuous channels are processed; the other channels (grippers, suction, modes)
// are copied from the input unchanged. The processor keeps the previously processed trajectory
// for stitching (see StitchOutcome) until reset().
// Construction: registry.build<PostProcessor>(config, "inference.postprocess", TrajectoryLayout{H, D});
// invalid options (negative limits, indices out of range, stitch longer than the horizon) throw
// ConfigError naming the config path.
// Real-time: implementations preallocate at construction; process() does not allocate once
// `out` has the layout (the first call sizes it). Not thread-safe: one runner owns one processor.
#pragma once

#include <cstdint>
#include <string_view>
#include <tuple>

#include "fluxvla/runtime/postprocess/post_process_report.h"
#include "fluxvla/runtime/postprocess/trajectory.h"

namespace fluxvla::postprocess {

// The action layout a processor is built for.
struct TrajectoryLayout {
  int64_t horizon = 0;     // H, rows per chunk
  int64_t action_dim = 0;  // D, channels per row
};

class PostProcessor {
 public:
  static constexpr std::string_view kRegistryCategory = "PostProcessor";
  using BuildArgs = std::tuple<TrajectoryLayout>;

  virtual ~PostProcessor() = default;

  // Processes one chunk. Throws InvalidArgument when `reference` does not have the layout or its
  // timing is invalid (then nothing changes, the stitching state included). Otherwise never
  // throws: per-joint failures fall back and are reported. The returned report stays valid until
  // the next call.
  virtual const PostProcessReport& process(const Trajectory& reference, Trajectory* out) = 0;

  // Forgets the previous trajectory (next call does not stitch) and solver warm starts.
  virtual void reset() = 0;

  virtual const TrajectoryLayout& layout() const = 0;
};

}  // namespace fluxvla::postprocess
