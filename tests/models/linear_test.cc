// models::Linear and LoRA: the plain layer equals torch::nn::Linear; adapters start as the base
// model, train only themselves, and merge (in the module and in a saved checkpoint) into a plain
// model with the same outputs; bad targets and broken checkpoints are named.
#include <torch/torch.h>

#include "fluxvla/core/config_io.h"
#include "fluxvla/core/error.h"
#include "fluxvla/models/decoder.h"
#include "fluxvla/models/linear.h"
#include "fluxvla/models/vla.h"
#include "fluxvla/models/weights.h"
#include "test_support.h"

namespace fluxvla::models {
namespace {

class LoraTest : public testing::FluxvlaTest {
 protected:
  void SetUp() override {
    FluxvlaTest::SetUp();
    seed_ = trace_seed(3);
    torch::manual_seed(seed_);
  }
  uint64_t seed_ = 0;
  testing::TempDir dir_;
};

DecoderModel tiny_decoder() {
  DecoderModelOptions o;
  o.vocab_size = 30;
  o.num_layers = 2;
  o.layer.hidden_size = 16;
  o.layer.intermediate_size = 24;
  o.layer.num_heads = 4;
  o.layer.num_kv_heads = 2;
  o.apply_family(DecoderFamily::kQwen2);  // q/k/v with bias: the merge must keep biases
  return DecoderModel(o);
}

LoraOptions lora(std::vector<std::string> targets, int64_t rank = 4, double alpha = 8) {
  LoraOptions o;
  o.targets = std::move(targets);
  o.rank = rank;
  o.alpha = alpha;
  return o;
}

// Gives every lora_B random values (it starts at zero) so the adapter changes the output.
void randomize_adapters(torch::nn::Module& m) {
  torch::NoGradGuard no_grad;
  for (auto& p : m.named_parameters()) {
    if (p.key().find("lora_B") != std::string::npos) p.value().normal_(0, 0.5);
  }
}

TEST_F(LoraTest, PlainLinearEqualsTorchLinear) {
  torch::manual_seed(seed_);
  torch::nn::Linear reference(7, 3);
  torch::manual_seed(seed_);
  Linear ours(7, 3);
  EXPECT_TRUE(torch::equal(reference->weight, ours->weight));
  EXPECT_TRUE(torch::equal(reference->bias, ours->bias));
  const torch::Tensor x = torch::randn({2, 5, 7});
  EXPECT_TRUE(torch::equal(reference->forward(x), ours->forward(x)));
  EXPECT_EQ(module_state_dict(*ours).size(), 2u);
}

TEST_F(LoraTest, AdapterStartsAsTheBaseModelAndTrainsOnlyItself) {
  auto model = tiny_decoder();
  const torch::Tensor ids = torch::randint(0, 30, {2, 6}, torch::kLong);
  torch::Tensor before;
  {
    torch::NoGradGuard g;
    before = model->forward(model->embed(ids));
  }
  const auto adapted = apply_lora(*model, lora({"q_proj", "v_proj"}));
  EXPECT_EQ(adapted, (std::vector<std::string>{"layers.0.self_attn.q_proj", "layers.0.self_attn.v_proj",
                                               "layers.1.self_attn.q_proj", "layers.1.self_attn.v_proj"}));
  {
    torch::NoGradGuard g;
    EXPECT_TRUE(torch::equal(model->forward(model->embed(ids)), before));
  }
  const auto params = model->named_parameters();
  ASSERT_NE(params.find("layers.1.self_attn.q_proj.lora_A.weight"), nullptr);
  EXPECT_EQ(params["layers.1.self_attn.q_proj.lora_A.weight"].sizes(), (std::vector<int64_t>{4, 16}));
  EXPECT_EQ(params["layers.1.self_attn.q_proj.lora_B.weight"].sizes(), (std::vector<int64_t>{16, 4}));
  EXPECT_FALSE(params["layers.1.self_attn.q_proj.weight"].requires_grad());
  EXPECT_FALSE(params["layers.1.self_attn.q_proj.bias"].requires_grad());
  EXPECT_TRUE(params["layers.1.self_attn.k_proj.weight"].requires_grad());  // not a target
  // A step moves the adapters and leaves the adapted base weights alone.
  const torch::Tensor w0 = params["layers.0.self_attn.q_proj.weight"].clone();
  model->forward(model->embed(ids)).pow(2).mean().backward();
  EXPECT_FALSE(params["layers.0.self_attn.q_proj.weight"].grad().defined());
  EXPECT_GT(params["layers.0.self_attn.q_proj.lora_B.weight"].grad().abs().sum().item<double>(), 0);
  EXPECT_TRUE(torch::equal(params["layers.0.self_attn.q_proj.weight"], w0));
}

TEST_F(LoraTest, MergedModelEqualsTheAdapterModel) {
  auto model = tiny_decoder();
  apply_lora(*model, lora({"layers.*.self_attn.*_proj", "up_proj"}, 3, 6));
  randomize_adapters(*model);
  model->eval();
  const torch::Tensor ids = torch::randint(0, 30, {3, 7}, torch::kLong);
  torch::NoGradGuard g;
  const torch::Tensor adapter_out = model->forward(model->embed(ids));
  save_safetensors(*model, dir_.path() / "adapter.safetensors");

  // 1. In the module.
  EXPECT_EQ(merge_lora(*model), 2 * 5);
  for (const auto& p : model->named_parameters())
    EXPECT_EQ(p.key().find("lora_"), std::string::npos) << p.key();
  const torch::Tensor merged_out = model->forward(model->embed(ids));
  EXPECT_LT((merged_out - adapter_out).abs().max().item<double>(), 1e-5);
  EXPECT_GT(adapter_out.abs().max().item<double>(), 0.1);

  // 2. In the saved checkpoint, loaded strictly into a model that never had adapters.
  torch::manual_seed(seed_ + 1);  // any other initialization: the strict load overwrites it
  auto plain = tiny_decoder();
  const StateDict merged =
      merge_lora_state_dict(read_state_dict(dir_.path() / "adapter.safetensors"), 6.0 / 3);
  EXPECT_TRUE(load_state_dict(*plain, merged).complete());
  const torch::Tensor plain_out = plain->forward(plain->embed(ids));
  EXPECT_LT((plain_out - adapter_out).abs().max().item<double>(), 1e-5);
  EXPECT_TRUE(torch::allclose(plain_out, merged_out, 0, 1e-6));
  // The adapter actually mattered: the base weights alone give other outputs.
  torch::manual_seed(seed_);  // the fixture's initialization: the adapted model's base weights
  auto base = tiny_decoder();
  EXPECT_GT((base->forward(base->embed(ids)) - adapter_out).abs().max().item<double>(), 1e-3);
}

TEST_F(LoraTest, BadTargetsAndBrokenCheckpointsAreNamed) {
  auto model = tiny_decoder();
  FLUXVLA_EXPECT_THROW_WITH(apply_lora(*model, lora({"q_prj"})), ConfigError,
                            "'q_prj' selects no linear layer", "did you mean 'q_proj'");
  FLUXVLA_EXPECT_THROW_WITH(apply_lora(*model, lora({"mlp"})), ConfigError, "'layers.0.mlp'",
                            "not a linear layer");
  FLUXVLA_EXPECT_THROW_WITH(apply_lora(*model, lora({"layers.*.mlp"})), ConfigError,
                            "'layers.*.mlp' selects no linear layer");
  FLUXVLA_EXPECT_THROW_WITH(apply_lora(*model, lora({}, 4)), ConfigError, "lora.targets");
  FLUXVLA_EXPECT_THROW_WITH(apply_lora(*model, lora({"q_proj"}, -1)), ConfigError, "lora.rank");
  EXPECT_TRUE(apply_lora(*model, lora({"q_proj"}, 0)).empty());  // rank 0: off
  apply_lora(*model, lora({"q_proj"}));
  EXPECT_THROW(apply_lora(*model, lora({"q_proj"})), InvalidArgument);  // already adapted

  StateDict state = module_state_dict(*model);
  StateDict no_b;
  for (const auto& e : state) {
    if (e.first != "layers.0.self_attn.q_proj.lora_B.weight") no_b.push_back(e);
  }
  FLUXVLA_EXPECT_THROW_WITH(merge_lora_state_dict(no_b, 1.0), InvalidArgument,
                            "layers.0.self_attn.q_proj.lora_A.weight", "lora_B");
  StateDict bad_shape = state;
  for (auto& e : bad_shape) {
    if (e.first == "layers.1.self_attn.q_proj.lora_A.weight") e.second = torch::zeros({4, 5});
  }
  FLUXVLA_EXPECT_THROW_WITH(merge_lora_state_dict(bad_shape, 1.0), InvalidArgument,
                            "layers.1.self_attn.q_proj", "do not fit");
}

TEST_F(LoraTest, PolicyConfigAddsAdaptersNextToFreezing) {
  Registry registry;
  register_models(registry);
  ModelEnv env;
  env.action_dim = 3;
  env.action_horizon = 4;
  env.state_dim = 5;
  env.state_history = 1;
  auto model = registry.build<VLA>(
      parse_yaml("{type: MlpPolicy, hidden: 16, lora: {targets: ['trunk.*'], rank: 2, alpha: 4}}", "m.yaml"),
      "model", env);
  int64_t adapters = 0;
  for (const auto& p : model->named_parameters()) {
    const bool is_adapter = p.key().find("lora_") != std::string::npos;
    adapters += is_adapter;
    if (p.key().rfind("trunk.", 0) == 0) {
      EXPECT_EQ(p.value().requires_grad(), is_adapter) << p.key();
    }
  }
  EXPECT_EQ(adapters, 2 * 2 * 1);  // depth 2 layers x (A, B); the ReLU entries are not linear
  FLUXVLA_EXPECT_THROW_WITH(
      registry.build<VLA>(
          parse_yaml("{type: MlpPolicy, lora: {rank: 2, targets: [trunk.*], alhpa: 4}}", "m.yaml"), "model",
          env),
      ConfigError, "alhpa", "did you mean 'alpha'");
}

}  // namespace
}  // namespace fluxvla::models
