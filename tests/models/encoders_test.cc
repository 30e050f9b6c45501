// Encoder slots (encoders.h): token shapes each encoder promises, geometry errors, padding
// invariance of the text encoders, and a flow policy trained end to end with non-default slots.
#include <torch/torch.h>

#include "fluxvla/core/config_io.h"
#include "fluxvla/core/error.h"
#include "fluxvla/models/encoders.h"
#include "fluxvla/models/vla.h"
#include "policy_fixtures.h"
#include "test_support.h"

namespace fluxvla::models {
namespace {

class EncodersTest : public testing::FluxvlaTest {
 protected:
  void SetUp() override {
    FluxvlaTest::SetUp();
    register_models(registry_);
    torch::manual_seed(trace_seed(4));
  }
  std::shared_ptr<VisionEncoder> vision(const std::string& yaml, ImageGeometry g = {32, 32, 3}) {
    return std::shared_ptr<VisionEncoder>(
        registry_.build<VisionEncoder>(parse_yaml(yaml, "v.yaml"), "vision", g));
  }
  std::shared_ptr<TextEncoder> text(const std::string& yaml, TextGeometry g = {40, 7, 24}) {
    return std::shared_ptr<TextEncoder>(
        registry_.build<TextEncoder>(parse_yaml(yaml, "t.yaml"), "language", g));
  }
  Registry registry_;
};

TEST_F(EncodersTest, VisionEncodersReturnTheTokensTheyDeclare) {
  struct Case {
    const char* yaml;
    int64_t tokens, width;
  };
  // ResNet grid: stem /2, max-pool /2, stage 2 /2 -> 32 / 8 = 4 cells per side.
  for (const Case& c :
       {Case{"{type: ConvEncoder, channels: [4, 8]}", 1, 8},
        Case{"{type: ConvEncoder, channels: [4, 8, 6], pooling: grid}", 4 * 4, 6},
        Case{"{type: SiglipVision, patch_size: 8, width: 16, heads: 2}", 4 * 4, 16},
        Case{"{type: ResNetVision}", 1, 64}, Case{"{type: ResNetVision, pooling: grid}", 4 * 4, 64}}) {
    SCOPED_TRACE(c.yaml);
    auto enc = vision(c.yaml);
    EXPECT_EQ(enc->num_tokens(), c.tokens);
    EXPECT_EQ(enc->width(), c.width);
    const torch::Tensor out = enc->forward(torch::rand({3, 3, 32, 32}) * 2 - 1);
    EXPECT_EQ(out.sizes(), (std::vector<int64_t>{3, c.tokens, c.width}));
    out.pow(2).mean().backward();
    for (const auto& p : enc->named_parameters()) {
      ASSERT_TRUE(p.value().grad().defined()) << p.key();
      EXPECT_TRUE(torch::isfinite(p.value().grad()).all().item<bool>()) << p.key();
    }
  }
  // Names a checkpoint maps onto: the SigLIP tower keeps HF's layout under `tower.`.
  const auto params = vision("{type: SiglipVision, patch_size: 8, width: 16, heads: 2}")->named_parameters();
  EXPECT_NE(params.find("tower.embeddings.patch_embedding.weight"), nullptr);
  EXPECT_NE(params.find("tower.encoder.layers.0.self_attn.q_proj.weight"), nullptr);
  EXPECT_NE(vision("{type: ResNetVision}")->named_parameters().find("tower.layer1.0.conv1.weight"), nullptr);
}

TEST_F(EncodersTest, GeometryAndOptionErrorsNameTheFix) {
  FLUXVLA_EXPECT_THROW_WITH(vision("{type: SiglipVision, patch_size: 5}"), ConfigError, "32x32",
                            "patch_size 5", "ResizeImages");
  FLUXVLA_EXPECT_THROW_WITH(vision("{type: SiglipVision, patch_size: 8}", {32, 48, 3}), ConfigError, "32x48",
                            "square");
  FLUXVLA_EXPECT_THROW_WITH(vision("{type: ConvEncoder, channels: []}"), ConfigError, "channels");
  FLUXVLA_EXPECT_THROW_WITH(vision("{type: SiglipVison}"), ConfigError, "SiglipVison", "SiglipVision");
  FLUXVLA_EXPECT_THROW_WITH(vision("{type: ResNetVision, stage_channels: [8], blocks_per_stage: [1, 1]}"),
                            ConfigError, "one entry per stage");
  FLUXVLA_EXPECT_THROW_WITH(text("{type: TransformerTextEncoder, decoder_family: rwkv}"), ConfigError,
                            "rwkv");
}

TEST_F(EncodersTest, TextEncodersIgnorePaddingAndTakeTheOwnersWidth) {
  for (const char* yaml :
       {"{type: TokenEmbedding}", "{type: TransformerTextEncoder, depth: 2, heads: 4, kv_heads: 2}",
        "{type: TransformerTextEncoder, decoder_family: llama, attention: causal, width: 16}"}) {
    SCOPED_TRACE(yaml);
    auto enc = text(yaml);
    EXPECT_EQ(enc->width(), std::string(yaml).find("width: 16") != std::string::npos ? 16 : 24);
    torch::NoGradGuard g;
    const torch::Tensor ids = torch::randint(0, 40, {2, 7}, torch::kLong);
    const torch::Tensor mask = torch::tensor({{1, 1, 1, 1, 0, 0, 0}, {1, 1, 1, 1, 1, 1, 1}}).to(torch::kBool);
    const torch::Tensor out = enc->forward(ids, mask);
    EXPECT_EQ(out.sizes(), (std::vector<int64_t>{2, 7, enc->width()}));
    torch::Tensor other = ids.clone();
    other.index_put_({0, 5}, (ids[0][5].item<int64_t>() + 1) % 40);  // a padded position
    const torch::Tensor again = enc->forward(other, mask);
    EXPECT_TRUE(
        torch::allclose(again.select(0, 0).narrow(0, 0, 4), out.select(0, 0).narrow(0, 0, 4), 0, 1e-6));
    other.index_put_({0, 1}, (ids[0][1].item<int64_t>() + 1) % 40);  // a real token
    EXPECT_FALSE(torch::allclose(enc->forward(other, mask).select(0, 0).narrow(0, 0, 4),
                                 out.select(0, 0).narrow(0, 0, 4), 0, 1e-6));
  }
}

TEST_F(EncodersTest, FlowPolicyTrainsWithNonDefaultSlots) {
  ModelEnv env;
  env.action_dim = 3;
  env.action_horizon = 4;
  env.cameras = {"observation.images.top"};
  env.camera_frames = 1;
  env.image_height = env.image_width = 16;
  env.max_prompt_length = 5;
  env.vocab_size = 30;
  auto model = registry_.build<VLA>(
      parse_yaml(
          "{type: FlowMatchingPolicy, width: 32, head: {type: CrossAttentionFlowHead, depth: 1, heads: 4},"
          " vision: {type: SiglipVision, patch_size: 8, width: 16, heads: 2},"
          " language: {type: TransformerTextEncoder, width: 16, depth: 1, heads: 2}}",
          "m.yaml"),
      "model", env);
  const auto params = model->named_parameters();
  EXPECT_NE(params.find("cameras.0.tower.embeddings.patch_embedding.weight"), nullptr);
  EXPECT_NE(params.find("language.decoder.layers.0.self_attn.q_proj.weight"), nullptr);
  EXPECT_NE(params.find("text_proj.weight"), nullptr);  // 16 -> 32
  Batch batch;
  batch.size = 8;
  batch.tensors["observation.images.top"] = torch::rand({8, 1, 3, 16, 16}) * 2 - 1;
  batch.tensors["lang.tokens"] = torch::randint(0, 30, {8, 5}, torch::kLong);
  batch.tensors["lang.mask"] = torch::ones({8, 5}, torch::kBool);
  batch.tensors["action"] = torch::randn({8, 4, 3});
  const auto [first, last, metrics] = testing_fixtures::overfit(*model, batch, 300, 3e-3, 20);
  EXPECT_LT(last, first / 5) << "first " << first << " last " << last;
}

}  // namespace
}  // namespace fluxvla::models
