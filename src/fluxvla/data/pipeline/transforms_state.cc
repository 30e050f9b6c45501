// Normalize, PadDim and DeltaActions: the state / action transforms, each with its exact inverse
// for predicted actions.
#include <algorithm>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/data/pipeline/transform.h"
#include "fluxvla/data/pipeline/transforms.h"

namespace fluxvla::data {

namespace {

// A float32 owning copy (the sample's arrays may be shared with the caller's raw observation).
Array float_copy(const Array& a) { return a.to(DType::kFloat32); }

struct NormalizeOptions {
  std::map<std::string, NormMode> modes;
  std::map<std::string, std::vector<bool>> masks;
  template <class V>
  void visit(V& v) {
    v.required(
        "modes", &modes,
        "{key: mode} with mode identity | mean_std | min_max | quantile (q01/q99) | quantile10 (q10/q90).");
    v.field("masks", &masks,
            "{key: [bool per dimension]}: true = normalize, false = leave as is (e.g. grippers).");
  }
  void validate() const {
    for (const auto& [key, _] : masks) {
      if (modes.count(key) == 0)
        throw ConfigError(fmt::format("masks.{}: no mode is given for this key", key));
    }
  }
};

// y = f(x) per the formulas of normalization.h, with the statistics of the sample's group
// (`source`). Inverse: denormalizes the same keys of the model output.
class Normalize final : public Transform {
 public:
  using Options = NormalizeOptions;
  Normalize(Options o, const TransformEnv& env) : o_(std::move(o)), stats_(env.stats) {
    bool needs_stats = false;
    for (const auto& [key, mode] : o_.modes) needs_stats |= mode != NormMode::kIdentity;
    if (needs_stats && (!stats_ || stats_->empty())) {
      throw ConfigError("modes: normalization needs statistics, but none were provided (data.stats)");
    }
  }
  void apply(Sample& sample, TransformContext&) const override { run(sample, sample_group(sample), false); }
  void invert(Sample& output, const Sample& raw) const override { run(output, sample_group(raw), true); }

 private:
  void run(Sample& sample, const std::string& group, bool inverse) const {
    for (const auto& [key, mode] : o_.modes) {
      if (!sample.contains(key) || mode == NormMode::kIdentity) continue;
      const KeyStats& stats = stats_->get(group, key);
      Array a = float_copy(sample.array(key));
      auto m = o_.masks.find(key);
      static const std::vector<bool> kAll;
      const std::vector<bool>& mask = m == o_.masks.end() ? kAll : m->second;
      const std::string where = fmt::format("'{}' (group '{}', {})", key, group, norm_mode_name(mode));
      if (inverse) {
        denormalize(mode, stats, a.mutable_span<float>(), mask, where);
      } else {
        normalize(mode, stats, a.mutable_span<float>(), mask, where);
      }
      sample.set(key, std::move(a));
    }
  }
  Options o_;
  std::shared_ptr<const NormalizationStats> stats_;
};

struct PadDimOptions {
  std::map<std::string, int64_t> dims;
  template <class V>
  void visit(V& v) {
    v.required(
        "dims", &dims,
        "{key: D_max}: zero-pads the last axis to D_max and writes <key>_dim_mask (bool [D_max], true for "
        "real dimensions).");
  }
  void validate() const {
    for (const auto& [key, d] : dims) {
      if (d <= 0) throw ConfigError(fmt::format("dims.{}: must be > 0, got {}", key, d));
    }
  }
};

// Inverse: cuts predicted keys back to the dimension of the group's statistics (the artifact's
// record of the robot's true action dimension).
class PadDim final : public Transform {
 public:
  using Options = PadDimOptions;
  PadDim(Options o, const TransformEnv& env) : o_(std::move(o)), stats_(env.stats) {}
  void apply(Sample& sample, TransformContext&) const override {
    for (const auto& [key, target] : o_.dims) {
      if (!sample.contains(key)) continue;
      const Array a = sample.array(key);  // a copy: setting the mask below may move the entries
      if (a.ndim() == 0) throw InvalidArgument(fmt::format("'{}': cannot pad a 0-d array", key));
      const int64_t d = a.dim(-1);
      if (d > target) {
        throw InvalidArgument(
            fmt::format("'{}': dimension {} exceeds the padded dimension {}", key, d, target));
      }
      std::vector<bool> mask(static_cast<size_t>(target), false);
      std::fill(mask.begin(), mask.begin() + d, true);
      sample.set(key + "_dim_mask", Array::from_bools(mask, {target}));
      if (d == target) continue;
      sample.set(key, resize_last_axis(a, target));
    }
  }
  void invert(Sample& output, const Sample& raw) const override {
    for (const auto& [key, target] : o_.dims) {
      if (!output.contains(key)) continue;
      const std::string group = sample_group(raw);
      if (!stats_ || !stats_->has(group, key)) {
        throw InvalidArgument(fmt::format(
            "cannot unpad '{}': no statistics of group '{}' give its true dimension", key, group));
      }
      const int64_t d = stats_->get(group, key).dim();
      const Array& a = output.array(key);
      if (a.dim(-1) != target) {
        throw InvalidArgument(fmt::format("'{}': model output has dimension {}, expected the padded {}", key,
                                          a.dim(-1), target));
      }
      output.set(key, resize_last_axis(a, d));
    }
  }

 private:
  // Copies the leading min(d, target) entries of every row into rows of `target` (zero-filled).
  static Array resize_last_axis(const Array& a, int64_t target) {
    Shape shape = a.shape();
    const int64_t d = shape.back();
    shape.back() = target;
    Array out = Array::zeros(a.dtype(), shape);
    const size_t es = dtype_size(a.dtype());
    const int64_t rows = d == 0 ? 0 : a.numel() / d;
    const int64_t keep = std::min(d, target);
    for (int64_t r = 0; r < rows; ++r) {
      std::memcpy(static_cast<uint8_t*>(out.raw_mutable()) + r * target * es,
                  static_cast<const uint8_t*>(a.raw()) + r * d * es, static_cast<size_t>(keep) * es);
    }
    return out;
  }
  Options o_;
  std::shared_ptr<const NormalizationStats> stats_;
};

struct DeltaActionsOptions {
  std::string action_key = "action";
  std::string state_key = "observation.state";
  std::vector<bool> mask;
  template <class V>
  void visit(V& v) {
    v.field("action_key", &action_key, "Action chunk [H, D_a] to make relative.");
    v.field("state_key", &state_key, "State [T, D_s] or [D_s]; its last row is the reference.");
    v.field("mask", &mask,
            "Per action dimension: true = relative to the state, false = absolute (grippers). Dimensions "
            "past the "
            "mask's end are absolute; empty = every dimension the state has.");
  }
};

// action[h, d] -= state[d] where the mask is true; inverse adds the raw (unnormalized) state back.
// Place it before Normalize so statistics and normalization see the same quantity.
class DeltaActions final : public Transform {
 public:
  using Options = DeltaActionsOptions;
  DeltaActions(Options o, const TransformEnv&) : o_(std::move(o)) {}
  void apply(Sample& sample, TransformContext&) const override {
    if (!sample.contains(o_.action_key)) return;  // inference: nothing to make relative
    shift(sample, sample, -1.0);
  }
  void invert(Sample& output, const Sample& raw) const override {
    if (!output.contains(o_.action_key)) return;
    shift(output, raw, +1.0);
  }

 private:
  void shift(Sample& target, const Sample& state_from, double sign) const {
    const Array state = float_copy(state_from.array(o_.state_key));
    const int64_t ds = state.ndim() == 0 ? 1 : state.dim(-1);
    const std::span<const float> s = state.span<float>();
    const float* ref = s.data() + (s.size() - static_cast<size_t>(ds));  // last row
    Array a = float_copy(target.array(o_.action_key));
    const int64_t da = a.dim(-1);
    const int64_t n = o_.mask.empty() ? std::min(da, ds) : static_cast<int64_t>(o_.mask.size());
    if (n > da || n > ds) {
      throw InvalidArgument(
          fmt::format("DeltaActions: mask covers {} dimensions, but '{}' has {} and '{}' has {}", n,
                      o_.action_key, da, o_.state_key, ds));
    }
    std::span<float> v = a.mutable_span<float>();
    for (size_t i = 0; i < v.size(); ++i) {
      const int64_t d = static_cast<int64_t>(i % static_cast<size_t>(da));
      if (d < n && (o_.mask.empty() || o_.mask[static_cast<size_t>(d)])) {
        v[i] = static_cast<float>(v[i] + sign * ref[d]);
      }
    }
    target.set(o_.action_key, std::move(a));
  }
  Options o_;
};

}  // namespace

void register_state_transforms(Registry& registry) {
  registry.add<Transform, DeltaActions>(
      "DeltaActions", "Actions relative to the current state on masked dimensions (grippers stay absolute).");
  registry.add<Transform, Normalize>(
      "Normalize",
      "Normalizes state / action keys with the run's statistics (per key mode and dimension mask).");
  registry.add<Transform, PadDim>("PadDim", "Zero-pads keys to a maximum dimension with a validity mask.");
}

}  // namespace fluxvla::data
