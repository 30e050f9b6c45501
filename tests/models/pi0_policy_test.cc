// Pi0Policy (VLM + action expert, pi0 and pi0.5) and its MixtureTransformer: the acceptance recipe
// of issue 6 for both variants, the cached prefix path against the joint pass, masks (padding,
// the prefix never seeing the suffix), RTC prefix conditioning, and configuration errors.
#include <torch/torch.h>

#include <fmt/format.h>

#include "fluxvla/core/config_io.h"
#include "fluxvla/core/error.h"
#include "fluxvla/models/action_expert.h"
#include "fluxvla/models/vla.h"
#include "fluxvla/models/weights.h"
#include "policy_fixtures.h"
#include "test_support.h"

namespace fluxvla::models {
namespace {

ModelEnv pi0_env() { return testing_fixtures::tiny_env(/*state_history=*/1); }
// Right-padded prompts of different lengths.
Batch pi0_batch(int64_t b, uint64_t seed) { return testing_fixtures::tiny_batch(b, seed, {1, true, 0.0}); }

std::string config(const std::string& variant, const std::string& extra = "") {
  return fmt::format(
      "{{type: Pi0Policy, variant: {}, width: 32, depth: 2, heads: 4, kv_heads: 1, head_dim: 8, "
      "intermediate_size: 64, expert_width: 16, expert_intermediate_size: 32, "
      "vision: {{type: SiglipVision, patch_size: 4, width: 16, depth: 1, heads: 2}}{}}}",
      variant, extra);
}

class Pi0PolicyTest : public testing::FluxvlaTest {
 protected:
  void SetUp() override {
    FluxvlaTest::SetUp();
    register_models(registry_);
  }
  std::shared_ptr<VLA> build(const std::string& yaml, uint64_t seed = 1, const ModelEnv& env = pi0_env()) {
    torch::manual_seed(seed);
    return registry_.build<VLA>(parse_yaml(yaml, "model.yaml"), "model", env);
  }
  Registry registry_;
  testing::TempDir dir_;
};

// pi0 leaves these without a gradient: the prefix's outputs are never read, only its keys and
// values, so the last VLM layer's queries, output projection, MLP and the final norm are unused.
bool unused_by_the_action_loss(const std::string& name) {
  for (const char* prefix :
       {"transformer.vlm.norm.", "transformer.vlm.layers.1.mlp.",
        "transformer.vlm.layers.1.post_attention_layernorm.", "transformer.vlm.layers.1.self_attn.q_proj.",
        "transformer.vlm.layers.1.self_attn.o_proj."}) {
    if (name.rfind(prefix, 0) == 0) return true;
  }
  return false;
}

TEST_F(Pi0PolicyTest, AcceptanceForBothVariants) {
  for (const char* variant : {"pi0", "pi05"}) {
    SCOPED_TRACE(variant);
    auto a = build(config(variant), 1);
    const Batch batch = pi0_batch(3, 4);
    a->forward(batch).loss.backward();
    int64_t checked = 0;
    for (const auto& p : a->named_parameters()) {
      if (unused_by_the_action_loss(p.key())) {
        EXPECT_FALSE(p.value().grad().defined() && p.value().grad().abs().sum().item<double>() > 0)
            << p.key();
        continue;
      }
      ASSERT_TRUE(p.value().grad().defined()) << p.key();
      EXPECT_TRUE(torch::isfinite(p.value().grad()).all().item<bool>()) << p.key();
      // pi05 starts with closed adaRMS gates (zero-initialized modulation), so everything upstream of
      // a gate has a zero gradient on the first step; pi0 has no gates.
      if (std::string(variant) == "pi0") {
        EXPECT_GT(p.value().grad().abs().sum().item<double>(), 0) << p.key();
      }
      ++checked;
    }
    EXPECT_GT(checked, 40);
    const auto params = a->named_parameters();
    const bool pi05 = std::string(variant) == "pi05";
    EXPECT_EQ(params.find("transformer.expert.layers.0.input_layernorm.linear.weight") != nullptr, pi05);
    EXPECT_EQ(params.find("state_proj.weight") != nullptr, !pi05);

    PredictOptions o;
    o.noise_seed = 3;
    torch::NoGradGuard g;
    const torch::Tensor p1 = a->predict_action(batch, o);
    EXPECT_EQ(p1.sizes(), (std::vector<int64_t>{3, 5, 4}));
    EXPECT_TRUE(torch::equal(p1, a->predict_action(batch, o)));
    o.noise_seed = 4;
    EXPECT_FALSE(torch::equal(p1, a->predict_action(batch, o)));
    o.noise_seed = 3;
    auto b = build(config(variant), 2);
    EXPECT_FALSE(torch::equal(p1, b->predict_action(batch, o)));
    save_safetensors(*a, dir_.path() / fmt::format("{}.safetensors", variant));
    EXPECT_TRUE(load_weights(*b, dir_.path() / fmt::format("{}.safetensors", variant)).complete());
    EXPECT_TRUE(torch::equal(p1, b->predict_action(batch, o)));
  }
}

TEST_F(Pi0PolicyTest, CachedPrefixPathEqualsTheJointPass) {
  const uint64_t seed = trace_seed(8);
  for (const bool adaptive : {false, true}) {
    SCOPED_TRACE(adaptive ? "adaRMS expert" : "RMSNorm expert");
    DecoderModelOptions vlm;
    vlm.vocab_size = 20;
    vlm.num_layers = 3;
    vlm.layer.hidden_size = 24;
    vlm.layer.intermediate_size = 40;
    vlm.layer.num_heads = 4;
    vlm.layer.num_kv_heads = 2;
    vlm.layer.head_dim = 6;
    vlm.apply_family(DecoderFamily::kGemma);
    torch::manual_seed(seed);
    MixtureTransformer mt(vlm, ActionExpertOptions{12, 20, adaptive ? 12 : 0});
    if (adaptive) {
      // Zero-initialized modulation would hide condition bugs: give it values.
      torch::NoGradGuard g;
      for (auto& p : mt->named_parameters()) {
        if (p.key().find("linear.") != std::string::npos) p.value().normal_(0, 0.2);
      }
    }
    const int64_t b = 2, p = 7, s = 5;
    const torch::Tensor prefix = torch::randn({b, p, 24}, torch::kFloat64);
    const torch::Tensor valid =
        torch::tensor({{1, 1, 1, 1, 1, 1, 1}, {1, 1, 1, 1, 0, 0, 0}}).to(torch::kBool);
    const torch::Tensor suffix = torch::randn({b, s, 12}, torch::kFloat64);
    const torch::Tensor cond = adaptive ? torch::randn({b, s, 12}, torch::kFloat64) : torch::Tensor();
    const torch::Tensor starts = torch::tensor({1, 1, 0, 0, 0}, torch::kLong);
    mt->to(torch::kFloat64);
    torch::NoGradGuard g;
    KVCache cache = mt->encode_prefix(prefix, valid);
    EXPECT_EQ(cache.length(0), p);
    const torch::Tensor cached = mt->decode_suffix(suffix, cond, valid, starts, cache);
    EXPECT_EQ(cache.length(0), p);  // read-only: the suffix is not appended
    const torch::Tensor joint = mt->forward_joint(prefix, valid, suffix, cond, starts);
    EXPECT_LT((cached - joint).abs().max().item<double>(), 1e-10);
    // Reusing the cache (every denoising step does) gives the same result.
    EXPECT_TRUE(torch::equal(cached, mt->decode_suffix(suffix, cond, valid, starts, cache)));
    // Padded prefix tokens are invisible: changing them changes nothing.
    torch::Tensor other = prefix.clone();
    other.narrow(1, 4, 3).select(0, 1).normal_();
    KVCache cache2 = mt->encode_prefix(other, valid);
    const torch::Tensor changed = mt->decode_suffix(suffix, cond, valid, starts, cache2);
    EXPECT_LT((changed.select(0, 1) - cached.select(0, 1)).abs().max().item<double>(), 1e-10);
    EXPECT_TRUE(torch::equal(changed.select(0, 0), cached.select(0, 0)));  // row 0's input did not change
    // Block structure: the state block (token 0) does not see the actions.
    torch::Tensor moved = suffix.clone();
    moved.narrow(1, 1, s - 1).normal_();
    const torch::Tensor with_moved = mt->decode_suffix(moved, cond, valid, starts, cache);
    EXPECT_LT((with_moved.narrow(1, 0, 1) - cached.narrow(1, 0, 1)).abs().max().item<double>(), 1e-10);
    EXPECT_GT((with_moved.narrow(1, 1, s - 1) - cached.narrow(1, 1, s - 1)).abs().max().item<double>(), 1e-3);
    FLUXVLA_EXPECT_THROW_WITH(mt->decode_suffix(suffix, cond, valid, torch::zeros({s}, torch::kLong), cache),
                              InvalidArgument, "open a block at 0");
  }
}

TEST_F(Pi0PolicyTest, PromptPaddingIsMaskedAndTheStateIsAnInputOfPi0Only) {
  for (const char* variant : {"pi0", "pi05"}) {
    SCOPED_TRACE(variant);
    auto model = build(config(variant));
    torch::NoGradGuard g;
    // pi05's adaRMS modulation starts at zero (gates closed: the expert ignores the prefix until it
    // trains), so give it values.
    for (auto& p : model->named_parameters()) {
      if (p.key().find("layernorm.linear.") != std::string::npos) p.value().normal_(0, 0.3);
    }
    Batch batch = pi0_batch(2, 6);
    batch.tensors["lang.mask"] = torch::tensor({{1, 1, 1, 0, 0, 0}, {1, 1, 1, 1, 1, 0}}).to(torch::kBool);
    PredictOptions o;
    o.noise_seed = 1;
    const torch::Tensor base = model->predict_action(batch, o);
    Batch padded_changed = batch;
    padded_changed.tensors["lang.tokens"] = batch.at("lang.tokens").clone();
    padded_changed.tensors["lang.tokens"].index_put_({0, 4}, 7);
    EXPECT_TRUE(torch::allclose(model->predict_action(padded_changed, o), base, 0, 1e-6));
    padded_changed.tensors["lang.tokens"].index_put_({0, 1}, 8);  // a real token
    EXPECT_FALSE(torch::allclose(model->predict_action(padded_changed, o), base, 0, 1e-6));
    Batch state_changed = batch;
    state_changed.tensors["observation.state"] = batch.at("observation.state") + 1;
    EXPECT_EQ(torch::equal(model->predict_action(state_changed, o), base), std::string(variant) == "pi05");
  }
}

TEST_F(Pi0PolicyTest, RtcPrefixConditioningReturnsThePrefixAndZeroGuidanceIsUnguided) {
  auto model = build(config("pi05", ", rtc_max_delay: 3"));
  torch::NoGradGuard g;
  const Batch batch = pi0_batch(2, 2);
  PredictOptions o;
  o.noise_seed = 9;
  const torch::Tensor plain = model->predict_action(batch, o);
  o.rtc_mode = RtcMode::kPrefix;
  o.prefix_length = 2;
  o.prefix_actions = torch::randn({2, 5, 4});
  const torch::Tensor conditioned = model->predict_action(batch, o);
  EXPECT_TRUE(torch::equal(conditioned.narrow(1, 0, 2), o.prefix_actions.narrow(1, 0, 2)));
  o.rtc_mode = RtcMode::kGuidanceVjp;
  o.schedule = GuidanceSchedule::kZeros;
  EXPECT_TRUE(torch::allclose(model->predict_action(batch, o), plain, 0, 1e-6));
}

TEST_F(Pi0PolicyTest, OverfitsATinyBatch) {
  for (const char* variant : {"pi0", "pi05"}) {
    SCOPED_TRACE(variant);
    auto model = build(config(variant));
    const Batch batch = pi0_batch(8, 11);
    const auto [first, last, metrics] = testing_fixtures::overfit(*model, batch, 400, 3e-3, 20);
    EXPECT_LT(last, first / 10) << "first " << first << " last " << last;
    PredictOptions o;
    o.noise_seed = 1;
    torch::NoGradGuard g;
    const double err = (model->predict_action(batch, o) - batch.at("action")).abs().mean().item<double>();
    EXPECT_LT(err, 0.3) << "mean |sampled - target| " << err;
  }
}

TEST_F(Pi0PolicyTest, FreezingReachesInsideTheTransformerAndBadConfigsAreNamed) {
  auto model = build(config("pi0", ", freeze: [vision, transformer.vlm]"));
  for (const auto& p : model->named_parameters()) {
    const bool frozen = p.key().rfind("vision.", 0) == 0 || p.key().rfind("transformer.vlm.", 0) == 0;
    EXPECT_EQ(p.value().requires_grad(), !frozen) << p.key();
  }
  FLUXVLA_EXPECT_THROW_WITH(build(config("pi0", ", freeze: [transformer.vlmm]")), ConfigError,
                            "did you mean 'transformer.vlm'");
  FLUXVLA_EXPECT_THROW_WITH(build(config("pi1")), ConfigError, "pi1");
  FLUXVLA_EXPECT_THROW_WITH(build(config("pi0", ", kv_heads: 3")), ConfigError, "kv_heads");
  ModelEnv odd = pi0_env();
  odd.image_height = odd.image_width = 18;
  FLUXVLA_EXPECT_THROW_WITH(build(config("pi0"), 1, odd), ConfigError, "18x18", "patch_size 4",
                            "ResizeImages");
  FLUXVLA_EXPECT_THROW_WITH(build(config("pi0", ", decoder_family: mamba")), ConfigError, "decoder_family",
                            "mamba");
  ModelEnv bare = pi0_env();
  bare.cameras.clear();
  bare.max_prompt_length = 0;
  FLUXVLA_EXPECT_THROW_WITH(build(config("pi0"), 1, bare), ConfigError, "cameras or a prompt");
}

}  // namespace
}  // namespace fluxvla::models
