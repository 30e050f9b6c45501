// The "adding a model" acceptance recipe (issue 6) for the MlpPolicy family: construction from
// config, finite gradients on every trainable parameter, save -> load -> identical predictions,
// predict determinism, per-sample weights, freezing, and overfitting a tiny batch (loss / 10).
#include <torch/torch.h>

#include "fluxvla/core/config_io.h"
#include "fluxvla/core/error.h"
#include "fluxvla/models/vla.h"
#include "fluxvla/models/weights.h"
#include "test_support.h"

namespace fluxvla::models {
namespace {

ModelEnv tiny_env() {
  ModelEnv e;
  e.action_dim = 4;
  e.action_horizon = 5;
  e.state_dim = 3;
  e.state_history = 2;
  e.cameras = {"observation.images.top"};
  e.camera_frames = 1;
  e.image_height = 16;
  e.image_width = 16;
  e.max_prompt_length = 6;
  e.vocab_size = 50;
  return e;
}

Batch tiny_batch(int64_t b, uint64_t seed) {
  torch::manual_seed(seed);
  Batch batch;
  batch.size = b;
  batch.tensors["observation.state"] = torch::randn({b, 2, 3});
  batch.tensors["observation.images.top"] = torch::rand({b, 1, 3, 16, 16}) * 2 - 1;
  batch.tensors["lang.tokens"] = torch::randint(0, 50, {b, 6}, torch::kLong);
  batch.tensors["lang.mask"] = torch::ones({b, 6}, torch::kBool);
  batch.tensors["action"] = torch::randn({b, 5, 4});
  batch.tensors["action_is_pad"] = torch::zeros({b, 5}, torch::kBool);
  return batch;
}

class MlpPolicyTest : public testing::FluxvlaTest {
 protected:
  void SetUp() override {
    FluxvlaTest::SetUp();
    register_models(registry_);
  }
  std::shared_ptr<VLA> build(const std::string& yaml, uint64_t seed = 1) {
    torch::manual_seed(seed);
    return registry_.build<VLA>(parse_yaml(yaml, "model.yaml"), "model", tiny_env());
  }
  Registry registry_;
  testing::TempDir dir_;
};

constexpr const char* kConfig =
    "{type: MlpPolicy, hidden: 32, depth: 2, conv_channels: [4, 8], token_embedding_dim: 8}";

TEST_F(MlpPolicyTest, ForwardBackwardGivesFiniteGradientsOnEveryTrainableParameter) {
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

TEST_F(MlpPolicyTest, SaveLoadGivesBitIdenticalPredictionsAndPredictIsDeterministic) {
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

TEST_F(MlpPolicyTest, PerSampleWeightsScaleEachSamplesLossAndPaddingIsMasked) {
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

TEST_F(MlpPolicyTest, FreezingNamesModulesAndParameterGroupsSkipDecayOnBiasesAndEmbeddings) {
  auto model = build("{type: MlpPolicy, hidden: 32, conv_channels: [4], freeze: [trunk]}");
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

TEST_F(MlpPolicyTest, OverfitsATinyBatch) {
  auto model = build(kConfig);
  const Batch batch = tiny_batch(8, 11);
  torch::optim::Adam opt(model->parameters(), torch::optim::AdamOptions(3e-3));
  double first = 0, last = 0;
  for (int step = 0; step < 400; ++step) {
    opt.zero_grad();
    const ForwardOutput out = model->forward(batch);
    out.loss.backward();
    opt.step();
    if (step == 0) first = out.loss.item<double>();
    last = out.loss.item<double>();
  }
  EXPECT_LT(last, first / 10) << "first " << first << " last " << last;
}

}  // namespace
}  // namespace fluxvla::models
