#include "fluxvla/models/policies/mlp_policy.h"

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/models/encoders.h"
#include "fluxvla/models/linear.h"
#include "fluxvla/models/vla.h"

namespace fluxvla::models {

namespace {

constexpr const char* kDefaultVision = "{type: ConvEncoder, channels: [16, 32, 64], pooling: mean}";

struct MlpPolicyOptions {
  int64_t hidden = 256;
  int64_t depth = 2;
  Component<VisionEncoder> vision{parse_yaml(kDefaultVision), ""};
  int64_t token_embedding_dim = 32;
  std::vector<std::string> freeze;
  LoraOptions lora;
  template <class V>
  void visit(V& v) {
    v.field("hidden", &hidden, "Width of the MLP trunk.");
    v.field("depth", &depth, "Hidden layers of the trunk (>= 1).");
    v.field("vision", &vision,
            "Camera encoder, one per camera (a VisionEncoder: ConvEncoder, SiglipVision, ResNetVision); its "
            "tokens are flattened into the trunk's input.");
    v.field("token_embedding_dim", &token_embedding_dim,
            "Prompt token embedding size (0: ignore the prompt).");
    v.field("freeze", &freeze, "Submodules to freeze: cameras, state_proj, token_embedding, trunk.");
    v.field("lora", &lora, "LoRA adapters on linear layers (merged into the weights on artifact export).");
  }
  void validate() const {
    if (hidden < 1 || depth < 1) throw ConfigError("hidden and depth must be >= 1");
    if (token_embedding_dim < 0) throw ConfigError("token_embedding_dim: must be >= 0");
  }
};

class MlpPolicy final : public VLA {
 public:
  using Options = MlpPolicyOptions;
  MlpPolicy(Options o, const BuildContext& ctx, const ModelEnv& env) : o_(std::move(o)), env_(env) {
    if (env_.action_dim <= 0 || env_.action_horizon <= 0) {
      throw ConfigError("MlpPolicy needs an action chunk (data: action_horizon > 0)");
    }
    int64_t features = 0;
    if (!env_.cameras.empty()) {
      cameras_ = register_module("cameras", torch::nn::ModuleList());
      const ImageGeometry geometry{env_.image_height, env_.image_width, 3};
      for (size_t i = 0; i < env_.cameras.size(); ++i) {
        auto enc = build_component(ctx, o_.vision, kDefaultVision, "vision", geometry);
        features += enc->num_tokens() * enc->width() * env_.camera_frames;
        cameras_->push_back(enc);
      }
    }
    if (env_.state_dim > 0) {
      state_proj_ = register_module("state_proj", Linear(env_.state_dim * env_.state_history, o_.hidden));
      features += o_.hidden;
    }
    if (env_.max_prompt_length > 0 && o_.token_embedding_dim > 0) {
      if (env_.vocab_size <= 0) throw ConfigError("MlpPolicy: the prompt needs a tokenizer vocabulary size");
      token_embedding_ =
          register_module("token_embedding", torch::nn::Embedding(env_.vocab_size, o_.token_embedding_dim));
      features += o_.token_embedding_dim;
    }
    if (features == 0)
      throw ConfigError("MlpPolicy: the batch has no cameras, state or prompt to condition on");
    trunk_ = register_module("trunk", torch::nn::Sequential());
    int64_t in = features;
    for (int64_t k = 0; k < o_.depth; ++k) {
      trunk_->push_back(Linear(in, o_.hidden));
      trunk_->push_back(torch::nn::Functional(torch::relu));
      in = o_.hidden;
    }
    head_ = register_module("head", Linear(in, env_.action_horizon * env_.action_dim));
    freeze(o_.freeze);
    apply_lora(*this, o_.lora);
  }

  std::vector<std::string> wrap_units() const override { return {"cameras.*", "trunk"}; }
  std::vector<std::string> freezable_modules() const override {
    std::vector<std::string> out;
    for (const auto& c : named_children()) {
      if (c.key() != "head") out.push_back(c.key());
    }
    return out;
  }

  ForwardOutput forward(const Batch& batch) override {
    const torch::Tensor pred = predict(batch);
    const torch::Tensor target = batch.at("action").to(torch::kFloat32);
    if (target.sizes() != pred.sizes()) {
      throw InvalidArgument(fmt::format("MlpPolicy: batch 'action' is {}, the model predicts {}",
                                        fmt::join(target.sizes(), "x"), fmt::join(pred.sizes(), "x")));
    }
    const torch::Tensor err = pred - target;
    const torch::Tensor per_sample = masked_action_mean(err * err, batch);
    ForwardOutput out;
    out.loss = weighted_sample_mean(per_sample, batch);
    torch::NoGradGuard no_grad;
    out.metrics = {{"mse", per_sample.mean().item<double>()},
                   {"l1", masked_action_mean(err.abs(), batch).mean().item<double>()}};
    return out;
  }

  torch::Tensor predict_action(const Batch& batch, const PredictOptions&) override { return predict(batch); }

 private:
  torch::Tensor predict(const Batch& batch) {
    std::vector<torch::Tensor> parts;
    for (size_t i = 0; i < env_.cameras.size(); ++i) {
      const torch::Tensor img = batch.at(env_.cameras[i]).to(torch::kFloat32);  // [B, T, 3, H, W]
      auto* enc = cameras_[i]->as<VisionEncoder>();
      const torch::Tensor f = enc->forward(img.flatten(0, 1));  // [B*T, C]
      parts.push_back(f.reshape({img.size(0), -1}));
    }
    if (state_proj_) {
      parts.push_back(
          torch::relu(state_proj_->forward(batch.at("observation.state").to(torch::kFloat32).flatten(1))));
    }
    if (token_embedding_) {
      const torch::Tensor mask = batch.at("lang.mask").to(torch::kFloat32).unsqueeze(-1);
      const torch::Tensor e = token_embedding_->forward(batch.at("lang.tokens").to(torch::kLong));
      parts.push_back((e * mask).sum(1) / mask.sum(1).clamp_min(1.0));
    }
    const torch::Tensor h = trunk_->forward(torch::cat(parts, 1));
    return head_->forward(h).reshape({-1, env_.action_horizon, env_.action_dim});
  }

  Options o_;
  ModelEnv env_;
  torch::nn::ModuleList cameras_{nullptr};
  Linear state_proj_{nullptr};
  torch::nn::Embedding token_embedding_{nullptr};
  torch::nn::Sequential trunk_{nullptr};
  Linear head_{nullptr};
};

}  // namespace

void register_mlp_policy(Registry& registry) {
  registry.add<VLA, MlpPolicy>(
      "MlpPolicy",
      "Direct regression: conv camera encoders + state + prompt embedding -> MLP -> action "
      "chunk; masked, weighted MSE.");
}

}  // namespace fluxvla::models
