#include "fluxvla/data/pipeline/online_adapter.h"

#include <cstring>

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::data {

OnlineAdapter::OnlineAdapter(std::vector<WindowSpec> windows,
                             std::shared_ptr<const TransformPipeline> pipeline, double fps, std::string group,
                             uint64_t seed)
    : windows_(std::move(windows)),
      pipeline_(std::move(pipeline)),
      fps_(fps),
      group_(std::move(group)),
      seed_(seed) {
  if (!(fps_ > 0)) throw InvalidArgument(fmt::format("OnlineAdapter: fps must be > 0, got {}", fps_));
  for (const WindowSpec& w : windows_) {
    for (int64_t o : w.offsets) {
      if (o > 0) {
        throw InvalidArgument(
            fmt::format("OnlineAdapter: window of '{}' reads {} steps into the future, which a live "
                        "observation cannot provide",
                        w.key, o));
      }
      history_ = std::max(history_, 1 - o);
    }
  }
}

void OnlineAdapter::reset() {
  step_ = 0;
  frames_.clear();
  last_raw_.reset();
}

Sample OnlineAdapter::prepare(const Sample& observation) {
  Sample raw;
  for (const auto& [key, value] : observation) raw.set(key, value);
  for (const WindowSpec& w : windows_) {
    const Array& now = observation.array(w.key);
    auto& hist = frames_[w.key];
    if (!hist.empty() && (hist.back().shape() != now.shape() || hist.back().dtype() != now.dtype())) {
      throw InvalidArgument(fmt::format("observation '{}' is {}, the previous step's was {}", w.key,
                                        now.describe(), hist.back().describe()));
    }
    hist.push_back(now.copy());
    while (static_cast<int64_t>(hist.size()) > history_) hist.pop_front();
    // hist holds steps [step_ - size + 1, step_].
    const int64_t first_kept = step_ - static_cast<int64_t>(hist.size()) + 1;
    const WindowFrames frames = window_frames(step_, step_ + 1, w.offsets);
    Shape shape = {static_cast<int64_t>(w.offsets.size())};
    shape.insert(shape.end(), now.shape().begin(), now.shape().end());
    Array stacked = Array::uninitialized(now.dtype(), shape);  // every frame copied below
    for (size_t i = 0; i < frames.frames.size(); ++i) {
      const Array& src = hist[static_cast<size_t>(frames.frames[i] - first_kept)];
      std::memcpy(static_cast<uint8_t*>(stacked.raw_mutable()) + i * now.nbytes(), src.raw(), now.nbytes());
    }
    raw.set(w.key, std::move(stacked));
    raw.set(w.key + "_is_pad",
            Array::from_bools(frames.is_pad, {static_cast<int64_t>(frames.is_pad.size())}));
  }
  raw.set("frame_index", Array::scalar<int64_t>(step_));
  raw.set("timestamp", Array::scalar<float>(static_cast<float>(static_cast<double>(step_) / fps_)));
  raw.set("source", group_);
  Sample model = raw;
  pipeline_->apply(model, seed_, 0, step_, /*training=*/false);
  last_raw_ = std::move(raw);
  ++step_;
  return model;
}

Array OnlineAdapter::postprocess(const Array& actions) const {
  if (!last_raw_) throw InvalidArgument("OnlineAdapter::postprocess: no observation was prepared yet");
  Sample out;
  out.set("action", actions);
  pipeline_->invert(out, *last_raw_);
  return out.array("action");
}

}  // namespace fluxvla::data
