// The "adding a model" acceptance recipe (issue 6) for the policy families (MlpPolicy,
// FlowMatchingPolicy): construction from config, finite gradients on every trainable parameter,
// save -> load -> identical predictions, predict determinism, per-sample weights, freezing,
// overfitting a tiny batch (loss / 10); and the flow conventions, training-time RTC masking and
// prefix conditioning of the flow family.
#include <torch/torch.h>

#include <fmt/format.h>

#include <map>
#include <set>

#include "fluxvla/core/config_io.h"
#include "fluxvla/core/error.h"
#include "fluxvla/models/flow_matching.h"
#include "fluxvla/models/linear.h"
#include "fluxvla/models/vla.h"
#include "fluxvla/models/weights.h"
#include "policy_fixtures.h"
#include "test_support.h"

namespace fluxvla::models {
namespace {

using testing_fixtures::tiny_batch;
using testing_fixtures::tiny_env;

class PolicyFamiliesTest : public testing::FluxvlaTest {
 protected:
  void SetUp() override {
    FluxvlaTest::SetUp();
    register_models(registry_);
  }
  std::shared_ptr<VLA> build(const std::string& yaml, uint64_t seed = 1) {
    torch::manual_seed(seed);
    return registry_.build<VLA>(parse_yaml(yaml, "model.yaml"), "model", tiny_env());
  }
  void overfit_flow(VLA& model);
  Registry registry_;
  testing::TempDir dir_;
};

constexpr const char* kConfig =
    "{type: MlpPolicy, hidden: 32, depth: 2, vision: {type: ConvEncoder, channels: [4, 8]}, "
    "token_embedding_dim: 8}";

TEST_F(PolicyFamiliesTest, ForwardBackwardGivesFiniteGradientsOnEveryTrainableParameter) {
  auto model = build(kConfig);
  const ForwardOutput out = model->forward(tiny_batch(4, 3));
  ASSERT_EQ(out.loss.dim(), 0);
  out.loss.backward();
  int64_t checked = 0;
  for (const auto& p : model->named_parameters()) {
    ASSERT_TRUE(p.value().grad().defined()) << p.key();
    EXPECT_TRUE(torch::isfinite(p.value().grad()).all().item<bool>()) << p.key();
    ++checked;
  }
  EXPECT_GT(checked, 8);
  EXPECT_EQ(model->predict_action(tiny_batch(4, 3), {}).sizes(), (std::vector<int64_t>{4, 5, 4}));
}

TEST_F(PolicyFamiliesTest, SaveLoadGivesBitIdenticalPredictionsAndPredictIsDeterministic) {
  auto a = build(kConfig, 1);
  auto b = build(kConfig, 2);  // other initial weights
  const Batch batch = tiny_batch(3, 9);
  torch::NoGradGuard no_grad;
  ASSERT_FALSE(torch::equal(a->predict_action(batch, {}), b->predict_action(batch, {})));
  save_safetensors(*a, dir_.path() / "m.safetensors");
  const LoadReport report = load_weights(*b, dir_.path() / "m.safetensors");
  EXPECT_TRUE(report.complete()) << report.summary();
  EXPECT_TRUE(torch::equal(a->predict_action(batch, {}), b->predict_action(batch, {})));
  EXPECT_TRUE(torch::equal(a->predict_action(batch, {}), a->predict_action(batch, {})));
}

TEST_F(PolicyFamiliesTest, PerSampleWeightsScaleEachSamplesLossAndPaddingIsMasked) {
  auto model = build(kConfig);
  torch::NoGradGuard no_grad;
  Batch batch = tiny_batch(2, 5);
  const double l0 =
      model
          ->forward(Batch{{{"observation.state", batch.at("observation.state").narrow(0, 0, 1)},
                           {"observation.images.top", batch.at("observation.images.top").narrow(0, 0, 1)},
                           {"lang.tokens", batch.at("lang.tokens").narrow(0, 0, 1)},
                           {"lang.mask", batch.at("lang.mask").narrow(0, 0, 1)},
                           {"action", batch.at("action").narrow(0, 0, 1)},
                           {"action_is_pad", batch.at("action_is_pad").narrow(0, 0, 1)}},
                          {},
                          1})
          .loss.item<double>();
  batch.tensors["weight"] = torch::tensor({2.0f, 0.0f});
  EXPECT_NEAR(model->forward(batch).loss.item<double>(), 2.0 * l0 / 2.0, 1e-6);  // mean over 2 samples
  // Padded steps do not count: changing their targets leaves the loss unchanged.
  batch.tensors.erase("weight");
  batch.tensors["action_is_pad"] =
      torch::tensor({{false, false, false, true, true}, {false, false, false, false, true}});
  const double padded = model->forward(batch).loss.item<double>();
  batch.tensors["action"] = batch.at("action").clone();
  batch.tensors["action"].index_put_({0, 4}, 100.0);
  EXPECT_NEAR(model->forward(batch).loss.item<double>(), padded, 1e-6);
}

TEST_F(PolicyFamiliesTest, FreezingNamesModulesAndParameterGroupsSkipDecayOnBiasesAndEmbeddings) {
  auto model =
      build("{type: MlpPolicy, hidden: 32, vision: {type: ConvEncoder, channels: [4]}, freeze: [trunk]}");
  for (const auto& p : model->named_parameters()) {
    EXPECT_EQ(p.value().requires_grad(), p.key().rfind("trunk.", 0) != 0) << p.key();
  }
  const auto groups = model->parameter_groups(0.1);
  ASSERT_EQ(groups.size(), 2u);
  for (const auto& name : groups[1].names) {
    EXPECT_TRUE(name.find("bias") != std::string::npos || name.find("embed") != std::string::npos) << name;
  }
  EXPECT_EQ(groups[0].weight_decay, 0.1);
  FLUXVLA_EXPECT_THROW_WITH(build("{type: MlpPolicy, freeze: [trunc]}"), ConfigError, "'trunc'",
                            "did you mean 'trunk'");
}

TEST_F(PolicyFamiliesTest, OverfitsATinyBatch) {
  auto model = build(kConfig);
  const Batch batch = tiny_batch(8, 11);
  const auto [first, last, metrics] = testing_fixtures::overfit(*model, batch, 400, 3e-3, 1);
  EXPECT_LT(last, first / 10) << "first " << first << " last " << last;
}

// ---- FlowMatchingPolicy ------------------------------------------------------------------------

constexpr const char* kFlow =
    "{type: FlowMatchingPolicy, width: 32, head: {type: CrossAttentionFlowHead, depth: 1, heads: 4}, vision: "
    "{type: ConvEncoder, channels: [4, "
    "8]}}";

TEST_F(PolicyFamiliesTest, FlowConventionsInterpolateAndIntegrateExactly) {
  torch::manual_seed(trace_seed(0));
  const torch::Tensor a = torch::randn({2, 5, 4}), eps = torch::randn({2, 5, 4});
  for (FlowConvention c : {FlowConvention::kPi0, FlowConvention::kGroot}) {
    const auto [x_clean, u] = flow_interpolate(a, eps, torch::full({2, 5}, flow_clean_time(c)), c);
    EXPECT_TRUE(torch::allclose(x_clean, a));
    const auto [x_noise, u2] = flow_interpolate(a, eps, torch::full({2, 5}, flow_noise_time(c)), c);
    EXPECT_TRUE(torch::allclose(x_noise, eps));
    // The path is straight: one Euler step with the exact velocity goes from noise to the actions.
    const double dt = flow_clean_time(c) - flow_noise_time(c);
    EXPECT_TRUE(torch::allclose(x_noise + dt * u, a, 1e-6, 1e-6));
    EXPECT_TRUE(torch::allclose(u, c == FlowConvention::kPi0 ? eps - a : a - eps));
  }
  // pi0: x_t = (1 - t) a + t eps at t = 0.25.
  const auto [x, u] = flow_interpolate(a, eps, torch::full({2, 5}, 0.25), FlowConvention::kPi0);
  EXPECT_TRUE(torch::allclose(x, 0.75 * a + 0.25 * eps));
  const torch::Tensor t = flow_sample_time(10000, 1.5, 1.0, FlowConvention::kPi0);
  EXPECT_GE(t.min().item<double>(), 0.001 - 1e-6);
  EXPECT_LE(t.max().item<double>(), 1.0 + 1e-6);
  EXPECT_NEAR(t.mean().item<double>(), 0.001 + 0.999 * 0.6, 0.02);  // Beta(1.5, 1) mean 0.6
  const torch::Tensor tg = flow_sample_time(10000, 1.5, 1.0, FlowConvention::kGroot);
  EXPECT_NEAR(tg.mean().item<double>(), 1 - (0.001 + 0.999 * 0.6), 0.02);
}

TEST_F(PolicyFamiliesTest, TrainingTimeRtcGivesThePrefixCleanTimeAndNoLoss) {
  const torch::Tensor t = torch::full({3, 6}, 0.7);
  const torch::Tensor d = torch::tensor({0, 2, 5}, torch::kLong);
  const auto [times, keep] = rtc_apply_delays(t, d, FlowConvention::kPi0);
  EXPECT_EQ(times[0][0].item<double>(), 0.7f);
  EXPECT_EQ(times[1][1].item<double>(), 0.0);
  EXPECT_NEAR(times[1][2].item<double>(), 0.7, 1e-6);
  EXPECT_EQ(keep[2].sum().item<double>(), 1.0);  // only position 5 counts
  EXPECT_EQ(keep[0].sum().item<double>(), 6.0);
  const auto [tg, kg] = rtc_apply_delays(t, d, FlowConvention::kGroot);
  EXPECT_EQ(tg[2][4].item<double>(), 1.0);
  for (DelayDistribution dist : {DelayDistribution::kUniform, DelayDistribution::kExponential}) {
    const torch::Tensor delays = rtc_sample_delays(5000, 4, dist, 1.0);
    EXPECT_GE(delays.min().item<int64_t>(), 0);
    EXPECT_LE(delays.max().item<int64_t>(), 3);
    const double zeros = (delays == 0).sum().item<double>() / 5000.0;
    EXPECT_NEAR(zeros,
                dist == DelayDistribution::kUniform
                    ? 0.25
                    : 1.0 / (1 + std::exp(-1.0) + std::exp(-2.0) + std::exp(-3.0)),
                0.03);
  }
}

TEST_F(PolicyFamiliesTest, FlowPolicyAcceptance) {
  auto a = build(kFlow, 1);
  const Batch batch = tiny_batch(4, 3);
  const ForwardOutput out = a->forward(batch);
  out.loss.backward();
  for (const auto& p : a->named_parameters()) {
    ASSERT_TRUE(p.value().grad().defined()) << p.key();
    EXPECT_TRUE(torch::isfinite(p.value().grad()).all().item<bool>()) << p.key();
  }
  PredictOptions o;
  o.noise_seed = 5;
  const torch::Tensor p1 = a->predict_action(batch, o);
  EXPECT_EQ(p1.sizes(), (std::vector<int64_t>{4, 5, 4}));
  EXPECT_TRUE(torch::equal(p1, a->predict_action(batch, o)));  // same seed: same chunk
  o.noise_seed = 6;
  EXPECT_FALSE(torch::equal(p1, a->predict_action(batch, o)));
  o.noise_seed = 5;
  auto b = build(kFlow, 2);
  save_safetensors(*a, dir_.path() / "f.safetensors");
  EXPECT_TRUE(load_weights(*b, dir_.path() / "f.safetensors").complete());
  EXPECT_TRUE(torch::equal(p1, b->predict_action(batch, o)));
  o.rtc_mode = RtcMode::kGuidanceVjp;
  o.prefix_length = 2;
  FLUXVLA_EXPECT_THROW_WITH(a->predict_action(batch, o), InvalidArgument, "needs prefix_actions [4, 5, 4]");
}

TEST_F(PolicyFamiliesTest, GuidanceWeightSchedules) {
  EXPECT_TRUE(torch::allclose(guidance_weights(6, 2, GuidanceWeights::kOnes),
                              torch::tensor({1.f, 1.f, 1.f, 1.f, 0.f, 0.f})));
  EXPECT_TRUE(torch::allclose(guidance_weights(6, 2, GuidanceWeights::kLinear),
                              torch::tensor({1.f, 1.f, 1.f, 0.5f, 0.f, 0.f})));
  EXPECT_TRUE(torch::allclose(guidance_weights(6, 2, GuidanceWeights::kExp),
                              torch::tensor({1.f, 1.f, 1.f, static_cast<float>(std::exp(-1.5)), 0.f, 0.f})));
  EXPECT_EQ(guidance_weights(6, 2, GuidanceWeights::kZeros).abs().sum().item<double>(), 0.0);
}

TEST_F(PolicyFamiliesTest, GuidanceMatchesItsFormulaAndTheVjpMatchesFiniteDifferences) {
  torch::manual_seed(trace_seed(3));
  const torch::Tensor m = torch::randn({2, 2}, torch::kFloat64);
  const auto fn = [&](const torch::Tensor& x) { return torch::tanh(torch::matmul(x, m)) + 0.3 * x * x; };
  const torch::Tensor x = torch::randn({1, 3, 2}, torch::kFloat64),
                      prev = torch::randn({1, 3, 2}, torch::kFloat64);
  const torch::Tensor w = torch::tensor({1.0, 0.5, 0.0}, torch::kFloat64);
  for (FlowConvention c : {FlowConvention::kPi0, FlowConvention::kGroot}) {
    const double t = c == FlowConvention::kPi0 ? 0.7 : 0.3;  // progress tau = 0.3 either way
    const double tau = 0.3;
    const double weight =
        std::min(5.0, ((1 - tau) / tau) * (tau * tau + (1 - tau) * (1 - tau)) / ((1 - tau) * (1 - tau)));
    const double sign = c == FlowConvention::kPi0 ? -1.0 : 1.0, tc = flow_clean_time(c);
    const torch::Tensor v = fn(x);
    const torch::Tensor none = torch::zeros({3}, torch::kFloat64);
    EXPECT_TRUE(torch::allclose(guided_velocity(fn, x, t, prev, none, 5.0, c, false), v));
    EXPECT_TRUE(torch::allclose(guided_velocity(fn, x, t, prev, none, 5.0, c, true), v));
    const torch::Tensor x_hat = x + (tc - t) * v;
    const torch::Tensor direct = v + sign * weight * w.view({1, 3, 1}) * (prev - x_hat);
    EXPECT_TRUE(torch::allclose(guided_velocity(fn, x, t, prev, w, 5.0, c, false), direct, 1e-9, 1e-12));
    // VJP: J^T u by central finite differences of x_hat, element by element.
    const torch::Tensor u = w.view({1, 3, 1}) * (prev - x_hat);
    torch::Tensor jt_u = torch::zeros_like(x);
    const double h = 1e-6;
    for (int64_t k = 0; k < x.numel(); ++k) {
      torch::Tensor e = torch::zeros_like(x);
      e.view({-1})[k] = h;
      const torch::Tensor xp = x + e, xm = x - e;
      const torch::Tensor dx_hat = (xp + (tc - t) * fn(xp) - (xm + (tc - t) * fn(xm))) / (2 * h);
      jt_u.view({-1})[k] = (dx_hat * u).sum();
    }
    const torch::Tensor expected = v + sign * weight * jt_u;
    const torch::Tensor got = guided_velocity(fn, x, t, prev, w, 5.0, c, true);
    EXPECT_LT((got - expected).abs().max().item<double>(), 1e-7);
  }
}

TEST_F(PolicyFamiliesTest, GuidedSamplingWithZeroWeightsEqualsUnguidedAndGuidancePullsTowardThePrefix) {
  auto model = build(kFlow, 1);
  const Batch batch = tiny_batch(2, 4);
  PredictOptions plain;
  plain.noise_seed = 9;
  const torch::Tensor free = model->predict_action(batch, plain);
  PredictOptions g = plain;
  g.prefix_actions = torch::randn({2, 5, 4});
  g.prefix_length = 2;
  for (RtcMode mode : {RtcMode::kGuidanceDirect, RtcMode::kGuidanceVjp}) {
    g.rtc_mode = mode;
    g.schedule = GuidanceSchedule::kZeros;
    EXPECT_TRUE(torch::allclose(model->predict_action(batch, g), free, 1e-6, 1e-6));
    g.schedule = GuidanceSchedule::kOnes;
    const torch::Tensor guided = model->predict_action(batch, g);
    const double before =
        (free.narrow(1, 0, 2) - g.prefix_actions.narrow(1, 0, 2)).abs().mean().item<double>();
    const double after =
        (guided.narrow(1, 0, 2) - g.prefix_actions.narrow(1, 0, 2)).abs().mean().item<double>();
    EXPECT_LT(after, before) << "guidance did not move the prefix toward the previous chunk";
  }
}

TEST_F(PolicyFamiliesTest, FlowPrefixConditioningReturnsExactlyThePrefix) {
  for (const char* convention : {"pi0", "groot"}) {
    auto model = build(std::string("{type: FlowMatchingPolicy, width: 32, head: {type: "
                                   "CrossAttentionFlowHead, depth: 1}, vision: {type: "
                                   "ConvEncoder, channels: [4]}, convention: ") +
                       convention + "}");
    const Batch batch = tiny_batch(2, 4);
    PredictOptions o;
    o.rtc_mode = RtcMode::kPrefix;
    o.prefix_length = 3;
    o.prefix_actions = torch::randn({2, 5, 4});
    const torch::Tensor out = model->predict_action(batch, o);
    EXPECT_TRUE(torch::equal(out.narrow(1, 0, 3), o.prefix_actions.narrow(1, 0, 3))) << convention;
    EXPECT_FALSE(torch::equal(out.narrow(1, 3, 2), o.prefix_actions.narrow(1, 3, 2))) << convention;
  }
}

TEST_F(PolicyFamiliesTest, AdaLnFlowHeadStartsAsIdentityBlocksAndLearnsTheContext) {
  auto model = build(
      "{type: FlowMatchingPolicy, width: 32, vision: {type: ConvEncoder, channels: [4]}, "
      "head: {type: CrossAttentionFlowHead, depth: 1, heads: 4, time_conditioning: adaln}}");
  const auto params = model->named_parameters();
  ASSERT_NE(params.find("head.blocks.0.norm2.linear.weight"), nullptr);  // adaptive norms, not LayerNorms
  EXPECT_EQ(params.find("head.blocks.0.norm2.weight"), nullptr);
  Batch batch = tiny_batch(4, 3);
  Batch other_image = batch;
  other_image.tensors["observation.images.top"] = -batch.at("observation.images.top");
  PredictOptions o;
  o.noise_seed = 2;
  {
    torch::NoGradGuard g;
    // adaLN-Zero: every gate is 0 at initialization, so the blocks (and with them the context) do
    // not touch the output yet.
    EXPECT_TRUE(torch::equal(model->predict_action(batch, o), model->predict_action(other_image, o)));
  }
  torch::optim::Adam opt(model->parameters(), torch::optim::AdamOptions(1e-2));
  for (int step = 0; step < 3; ++step) {
    opt.zero_grad();
    model->forward(batch).loss.backward();
    for (const auto& p : model->named_parameters()) {
      ASSERT_TRUE(p.value().grad().defined()) << p.key();
      ASSERT_TRUE(torch::isfinite(p.value().grad()).all().item<bool>()) << p.key();
    }
    opt.step();
  }
  torch::NoGradGuard g;
  EXPECT_FALSE(torch::equal(model->predict_action(batch, o), model->predict_action(other_image, o)));
  FLUXVLA_EXPECT_THROW_WITH(
      build(
          "{type: FlowMatchingPolicy, head: {type: CrossAttentionFlowHead, time_conditioning: adaLN-zero}}"),
      ConfigError, "time_conditioning");
}

TEST_F(PolicyFamiliesTest, PerEmbodimentLayersAreSelectedBySampleSource) {
  auto model = build(
      "{type: FlowMatchingPolicy, width: 32, head: {type: CrossAttentionFlowHead, depth: 1, heads: 4}, "
      "vision: {type: ConvEncoder, channels: [4]}, "
      "embodiments: [arm, "
      "humanoid]}");
  const auto params = model->named_parameters();
  EXPECT_EQ(params["state_proj.weight"].sizes(), (std::vector<int64_t>{2, 6, 32}));  // [E, in, out]
  EXPECT_EQ(params["head.action_in.weight"].sizes(), (std::vector<int64_t>{2, 4, 32}));
  EXPECT_EQ(params["head.velocity_out.weight"].sizes(), (std::vector<int64_t>{2, 32, 4}));
  Batch batch = tiny_batch(3, 2);
  batch.strings["source"] = {"arm", "humanoid", "arm"};
  model->forward(batch).loss.backward();
  for (const auto& p : model->named_parameters()) {
    ASSERT_TRUE(p.value().grad().defined()) << p.key();
    EXPECT_TRUE(torch::isfinite(p.value().grad()).all().item<bool>()) << p.key();
  }
  PredictOptions o;
  o.noise_seed = 4;
  torch::NoGradGuard g;
  const torch::Tensor before = model->predict_action(batch, o);
  for (const char* name : {"state_proj.weight", "head.action_in.weight", "head.velocity_out.weight"}) {
    params[name][1].normal_();  // only the humanoid's weights
  }
  const torch::Tensor after = model->predict_action(batch, o);
  EXPECT_TRUE(torch::equal(before.select(0, 0), after.select(0, 0)));
  EXPECT_TRUE(torch::equal(before.select(0, 2), after.select(0, 2)));
  EXPECT_FALSE(torch::allclose(before.select(0, 1), after.select(0, 1)));
  batch.strings["source"] = {"arm", "quadruped", "arm"};
  FLUXVLA_EXPECT_THROW_WITH(model->predict_action(batch, o), InvalidArgument, "'quadruped'", "arm, humanoid");
  batch.strings.erase("source");
  FLUXVLA_EXPECT_THROW_WITH(model->predict_action(batch, o), InvalidArgument, "'source'");
  FLUXVLA_EXPECT_THROW_WITH(build("{type: FlowMatchingPolicy, embodiments: [arm, arm]}"), ConfigError,
                            "'arm' is listed twice");
}

TEST_F(PolicyFamiliesTest, FlowPolicyOverfitsATinyBatch) {
  for (const char* head : {"{type: CrossAttentionFlowHead, depth: 2}",
                           "{type: CrossAttentionFlowHead, depth: 2, time_conditioning: adaln}",
                           "{type: MlpFlowHead, hidden: 128}"}) {
    SCOPED_TRACE(head);
    auto model =
        build(fmt::format("{{type: FlowMatchingPolicy, width: 64, vision: {{type: ConvEncoder, channels: "
                          "[8]}}, rtc_max_delay: 3, "
                          "head: {}}}",
                          head));
    overfit_flow(*model);
  }
  FLUXVLA_EXPECT_THROW_WITH(
      build("{type: FlowMatchingPolicy, width: 30, head: {type: CrossAttentionFlowHead, heads: 4}}"),
      ConfigError, "width 30 must be a multiple of heads 4");
  FLUXVLA_EXPECT_THROW_WITH(build("{type: FlowMatchingPolicy, head: {type: DitHead}}"), ConfigError,
                            "DitHead", "CrossAttentionFlowHead");
}

void PolicyFamiliesTest::overfit_flow(VLA& flow) {
  VLA* model = &flow;
  const Batch batch = tiny_batch(8, 11);
  const auto [first, last, metrics] = testing_fixtures::overfit(*model, batch, 600, 2e-3, 20);
  EXPECT_LT(last, first / 10) << "first " << first << " last " << last;
  // Sampling then lands near the memorized chunks.
  PredictOptions o;
  o.noise_seed = 1;
  const double err = (model->predict_action(batch, o) - batch.at("action")).abs().mean().item<double>();
  EXPECT_LT(err, 0.3) << "mean |sampled - target| " << err;
}

}  // namespace
}  // namespace fluxvla::models

namespace fluxvla::models {
namespace {

// Every family's declared wrap units and freezable modules name real submodules.
TEST_F(PolicyFamiliesTest, WrapUnitsAndFreezableModulesNameRealSubmodules) {
  for (const char* yaml : {kConfig, kFlow,
                           "{type: Pi0Policy, width: 32, heads: 4, head_dim: 8, expert_width: 16, "
                           "vision: {type: SiglipVision, patch_size: 4, width: 16, heads: 2}}",
                           "{type: AutoregressivePolicy, width: 32, heads: 4, bins: {num_bins: 16}, "
                           "vision: {type: SiglipVision, patch_size: 4, width: 16, heads: 2}}"}) {
    SCOPED_TRACE(yaml);
    auto model = build(yaml);
    std::vector<std::string> names;
    for (const auto& m : model->named_modules("", /*include_self=*/false)) names.push_back(m.key());
    const auto units = model->wrap_units();
    EXPECT_FALSE(units.empty());
    for (const std::string& unit : units) {
      const bool found = std::any_of(names.begin(), names.end(), [&](const std::string& n) {
        return n == unit || match_name_pattern(unit, n);
      });
      EXPECT_TRUE(found) << "wrap unit '" << unit << "' matches no submodule";
    }
    for (const std::string& m : model->freezable_modules()) {
      auto fresh = build(yaml);
      fresh->freeze({m});
      int64_t frozen = 0;
      for (const auto& p : fresh->parameters()) frozen += !p.requires_grad();
      EXPECT_GT(frozen, 0) << "freezing '" << m << "' froze nothing";
    }
  }
}

// model.lora works in every family: adapters on the named layers, only they (and what the family
// does not freeze) train, and a merged copy predicts the same.
TEST_F(PolicyFamiliesTest, EveryFamilyTakesLoraAdapters) {
  const std::string lora = "lora: {targets: [q_proj, v_proj], rank: 2, alpha: 4}";
  for (const std::string& yaml :
       {std::string("{type: MlpPolicy, hidden: 32, vision: {type: ConvEncoder, channels: [4]}, "
                    "lora: {targets: ['trunk.*'], rank: 2, alpha: 4}}"),
        std::string(
            "{type: FlowMatchingPolicy, width: 32, head: {type: CrossAttentionFlowHead, depth: 1}, ") +
            lora + "}",
        "{type: Pi0Policy, width: 32, heads: 4, head_dim: 8, expert_width: 16, "
        "vision: {type: SiglipVision, patch_size: 4, width: 16, heads: 2}, " +
            lora + "}",
        "{type: AutoregressivePolicy, width: 32, heads: 4, bins: {num_bins: 16}, "
        "vision: {type: SiglipVision, patch_size: 4, width: 16, heads: 2}, " +
            lora + "}"}) {
    SCOPED_TRACE(yaml);
    auto model = build(yaml);
    int64_t adapters = 0;
    for (const auto& p : model->named_parameters()) {
      if (p.key().find(".lora_") != std::string::npos) {
        ++adapters;
        EXPECT_TRUE(p.value().requires_grad()) << p.key();
      }
    }
    EXPECT_GE(adapters, 4);
    // Two SGD steps over every parameter: the adapted layers' base weights and biases stay
    // bit-identical, both adapter matrices move (B first, zero-initialized; then A), and so do
    // layers without adapters (LoRA freezes only what it adapts).
    std::map<std::string, torch::Tensor> before;
    for (const auto& p : model->named_parameters()) before[p.key()] = p.value().detach().clone();
    {
      torch::optim::SGD sgd(model->parameters(), torch::optim::SGDOptions(0.5));
      for (int step = 0; step < 2; ++step) {
        sgd.zero_grad();
        model->forward(tiny_batch(4, 3)).loss.backward();
        sgd.step();
      }
    }
    std::set<std::string> adapted_layers;
    for (const auto& [name, _] : before) {
      const size_t at = name.find(".lora_A.weight");
      if (at != std::string::npos) adapted_layers.insert(name.substr(0, at));
    }
    EXPECT_EQ(static_cast<int64_t>(adapted_layers.size()) * 2, adapters);
    int64_t moved_adapters = 0, moved_others = 0;
    for (const auto& p : model->named_parameters()) {
      const bool moved = !torch::equal(p.value(), before.at(p.key()));
      if (p.key().find(".lora_") != std::string::npos) {
        moved_adapters += moved;
        // An adapter may only stay put on a dead path (no gradient reaches it: pi0's last VLM
        // layer's q_proj, whose queries only feed the VLM's unused last MLP).
        const bool has_gradient =
            p.value().grad().defined() && p.value().grad().abs().sum().item<double>() > 0;
        EXPECT_TRUE(moved || !has_gradient) << p.key() << ": an adapter with a gradient did not train";
      } else if (adapted_layers.count(p.key().substr(0, p.key().rfind('.'))) != 0) {
        EXPECT_FALSE(moved) << p.key() << ": the base of an adapted layer trained";
      } else {
        moved_others += moved;
      }
    }
    EXPECT_GE(moved_adapters, adapters - 2);
    EXPECT_GT(moved_others, 0);
    torch::NoGradGuard g;
    for (auto& p : model->named_parameters()) {
      if (p.key().find("lora_B") != std::string::npos) p.value().normal_(0, 0.3);
    }
    model->eval();
    PredictOptions o;
    o.noise_seed = 2;
    const Batch batch = tiny_batch(2, 5);
    const torch::Tensor adapted = model->predict_action(batch, o);
    EXPECT_GE(merge_lora(*model), 2);
    EXPECT_TRUE(torch::allclose(model->predict_action(batch, o), adapted, 1e-4, 1e-4));
  }
}

}  // namespace
}  // namespace fluxvla::models
