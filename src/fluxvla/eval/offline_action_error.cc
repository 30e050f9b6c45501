#include <cmath>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/data/pipeline/collator.h"
#include "fluxvla/data/pipeline/source.h"
#include "fluxvla/data/pipeline/transform.h"
#include "fluxvla/eval/evaluator.h"
#include "fluxvla/io/atomic_file_writer.h"
#include "fluxvla/models/tensor_convert.h"

namespace fluxvla::eval {

namespace {

struct OfflineActionErrorOptions {
  ConfigValue dataset;
  std::vector<int64_t> episodes;
  int64_t max_samples = 0;
  int64_t batch_size = 16;
  template <class V>
  void visit(V& v) {
    v.field("dataset", &dataset,
            "Dataset block ({type: LeRobotDataset, ...}); null: the artifact's training dataset config.");
    v.field("episodes", &episodes, "Episodes to evaluate (held-out ones; empty: the dataset block's own).");
    v.field("max_samples", &max_samples, "Evenly spaced samples to evaluate (0: all).");
    v.field("batch_size", &batch_size, "Samples per forward pass.");
  }
  void validate() const {
    if (max_samples < 0) throw ConfigError("max_samples: must be >= 0");
    if (batch_size < 1) throw ConfigError("batch_size: must be >= 1");
  }
};

class OfflineActionError final : public Evaluator {
 public:
  using Options = OfflineActionErrorOptions;
  explicit OfflineActionError(Options o) : o_(std::move(o)) {}

  nlohmann::ordered_json evaluate(const Registry& registry, const EvalContext& context) override {
    train::Policy policy = context.load_policy();
    const std::filesystem::path& out_dir = context.out_dir;
    const ConfigValue* data = policy.config.find("data");
    if (data == nullptr) throw FormatError("artifact config has no `data` section");
    ConfigValue dataset = o_.dataset.is_null() ? *data->find("dataset") : o_.dataset;
    if (!o_.episodes.empty()) {
      ConfigValue::List eps;
      for (int64_t e : o_.episodes) eps.push_back(ConfigValue::integer(e));
      dataset.set("episodes", ConfigValue::list(std::move(eps)));
    }
    std::unique_ptr<data::SampleSource> source = registry.build<data::SampleSource>(dataset, "eval.dataset");
    const data::TransformEnv env{policy.stats};
    const data::TransformPipeline transforms =
        data::TransformPipeline::build(registry, *data->find("transforms"), "data.transforms", env);
    const std::unique_ptr<data::Collator> collator =
        registry.build<data::Collator>(*data->find("collator"), "data.collator");

    const int64_t n = source->size();
    const int64_t count = o_.max_samples > 0 ? std::min(n, o_.max_samples) : n;
    const int64_t dim = policy.env.action_dim;
    std::vector<double> l1(1), sq(1), base_l1(1), base_sq(1);
    int64_t raw_dim = -1, valid = 0;
    std::vector<double> mean_action;
    torch::NoGradGuard no_grad;
    for (int64_t begin = 0; begin < count; begin += o_.batch_size) {
      const int64_t end = std::min(count, begin + o_.batch_size);
      std::vector<Sample> raws, inputs;
      for (int64_t v = begin; v < end; ++v) {
        const int64_t index = count == n ? v : v * n / count;
        Sample raw = source->get({index, 0, 0});
        Sample in = raw;
        transforms.apply(in, 0, 0, index, /*training=*/false);
        raws.push_back(std::move(raw));
        inputs.push_back(std::move(in));
      }
      const torch::Tensor pred =
          policy.model->predict_action(models::batch_from_sample(collator->collate(inputs)), {}).contiguous();
      for (size_t i = 0; i < raws.size(); ++i) {
        Sample out;
        out.set("action", models::array_from_tensor(pred[static_cast<int64_t>(i)]));
        transforms.invert(out, raws[i]);
        const Array robot = out.array("action").to(DType::kFloat32);
        const Array target = raws[i].array("action").to(DType::kFloat32);
        if (robot.shape() != target.shape()) {
          throw InvalidArgument(
              fmt::format("prediction {} and recorded chunk {} differ in shape after the inverse "
                          "transforms",
                          robot.describe(), target.describe()));
        }
        const int64_t d = target.dim(-1), h = target.dim(0);
        if (raw_dim < 0) {
          raw_dim = d;
          l1.assign(d, 0), sq.assign(d, 0), base_l1.assign(d, 0), base_sq.assign(d, 0);
          mean_action.assign(d, 0);
          const std::string group = data::sample_group(raws[i]);
          if (policy.stats->has(group, "action") && policy.stats->get(group, "action").dim() == d) {
            mean_action = policy.stats->get(group, "action").mean;
          }
        }
        const Array pad = raws[i].contains("action_is_pad") ? raws[i].array("action_is_pad") : Array();
        for (int64_t r = 0; r < h; ++r) {
          if (pad.numel() == h && pad.span<bool>()[static_cast<size_t>(r)]) continue;
          ++valid;
          for (int64_t k = 0; k < d; ++k) {
            const double e = robot.at<float>({r, k}) - target.at<float>({r, k});
            const double b = mean_action[k] - target.at<float>({r, k});
            l1[k] += std::abs(e), sq[k] += e * e, base_l1[k] += std::abs(b), base_sq[k] += b * b;
          }
        }
      }
    }
    (void)dim;
    auto per_dim = [&](const std::vector<double>& v) {
      std::vector<double> out;
      for (double x : v) out.push_back(valid > 0 ? x / static_cast<double>(valid) : 0.0);
      return out;
    };
    auto mean_of = [](const std::vector<double>& v) {
      double s = 0;
      for (double x : v) s += x;
      return v.empty() ? 0.0 : s / static_cast<double>(v.size());
    };
    const auto l1d = per_dim(l1), msed = per_dim(sq), bl1 = per_dim(base_l1), bmse = per_dim(base_sq);
    nlohmann::ordered_json summary = {
        {"evaluator", "OfflineActionError"},
        {"artifact", policy.dir.string()},
        {"checkpoint", policy.manifest.info.value("checkpoint", "")},
        {"samples", count},
        {"valid_steps", valid},
        {"units", "robot space: denormalized, delta actions undone, padding cut"},
        {"l1_mean", mean_of(l1d)},
        {"mse_mean", mean_of(msed)},
        {"l1_per_dim", l1d},
        {"mse_per_dim", msed},
        {"mean_action_baseline", {{"l1_mean", mean_of(bl1)}, {"mse_mean", mean_of(bmse)}}}};
    std::filesystem::create_directories(out_dir);
    io::AtomicFileWriter w(out_dir / "summary.json");
    w.write(summary.dump(2) + "\n");
    w.commit();
    return summary;
  }

 private:
  Options o_;
};

}  // namespace

void register_offline_evaluators(Registry& registry) {
  registry.add<Evaluator, OfflineActionError>(
      "OfflineActionError", "Action L1 / MSE per dimension in robot units on held-out episodes (offline).");
}

EvalContext make_eval_context(const Registry& registry, const std::filesystem::path& artifact,
                              const std::filesystem::path& out_dir) {
  EvalContext c;
  c.artifact = artifact;
  c.out_dir = out_dir;
  c.load_policy = [&registry, artifact] { return train::load_policy(registry, artifact); };
  return c;
}

}  // namespace fluxvla::eval
