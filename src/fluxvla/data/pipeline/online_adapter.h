// OnlineAdapter: builds the model-facing sample from live observations (simulator, robot,
// server request) with the same windows and the same registered transforms as training, and
// maps predicted actions back to robot space (issue 5 "Online adapter").
//
// prepare(observation): `observation` holds one time step: cameras uint8 [H, W, 3], state [D],
// `task`, and any other keys the pipeline reads. Windowed keys get their time axis from the
// adapter's history of this episode, exactly as the dataset source builds them: offset o at step
// t reads step t + o, clamped to the episode's first step and marked in `<key>_is_pad` (future
// offsets are not allowed online). The sample also gets frame_index = t, timestamp = t / fps
// and source = the normalization group; then the pipeline runs with training = false.
// A frame read from a dataset and the same frame passed here give identical model inputs
// (tests/data/pipeline/online_adapter_test.cc).
// postprocess(actions): the pipeline's inverse (denormalize, add back the state of delta
// actions, cut padding) on a [H, D] chunk of the last prepare()'s observation.
// reset() starts a new episode. Not thread-safe: one adapter per control loop.
#pragma once

#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "fluxvla/core/sample.h"
#include "fluxvla/data/pipeline/transform.h"
#include "fluxvla/data/pipeline/windows.h"

namespace fluxvla::data {

class OnlineAdapter {
 public:
  // `windows`: the observation windows of the training source (the action window excluded).
  // Throws InvalidArgument on a positive offset.
  OnlineAdapter(std::vector<WindowSpec> windows, std::shared_ptr<const TransformPipeline> pipeline,
                double fps, std::string group = "default", uint64_t seed = 0);

  Sample prepare(const Sample& observation);
  // `actions` [H, D] normalized (model space) -> robot space. Throws before any prepare().
  Array postprocess(const Array& actions) const;
  void reset();
  int64_t step() const { return step_; }

 private:
  std::vector<WindowSpec> windows_;
  std::shared_ptr<const TransformPipeline> pipeline_;
  double fps_;
  std::string group_;
  uint64_t seed_;
  int64_t step_ = 0;
  int64_t history_ = 1;                              // steps kept per key
  std::map<std::string, std::deque<Array>> frames_;  // most recent last
  std::optional<Sample> last_raw_;
};

}  // namespace fluxvla::data
