// Vision blocks: patch embedding against an explicit patch product, SigLIP names (HF
// SiglipVisionModel without the "vision_model." prefix and head), ResNet layout and gradients.
#include <torch/torch.h>

#include <set>
#include <string>
#include <vector>

#include "fluxvla/models/resnet.h"
#include "fluxvla/models/vision.h"
#include "test_support.h"

namespace fluxvla::models {
namespace {

class VisionBlocksTest : public testing::FluxvlaTest {
 protected:
  void SetUp() override {
    FluxvlaTest::SetUp();
    torch::manual_seed(trace_seed(99));
  }
};

VisionTransformerOptions tiny_vit() {
  VisionTransformerOptions o;
  o.hidden_size = 24;
  o.intermediate_size = 40;
  o.num_layers = 2;
  o.num_heads = 3;
  o.image_size = 16;
  o.patch_size = 4;
  return o;
}

TEST_F(VisionBlocksTest, PatchEmbeddingIsALinearMapOfEachPatchRowMajor) {
  PatchEmbedding embed(PatchEmbeddingOptions{3, 4, 10, true});
  const auto pixels = torch::randn({2, 3, 8, 12});
  const auto tokens = embed(pixels);
  ASSERT_EQ(tokens.sizes(), (std::vector<int64_t>{2, 6, 10}));
  const auto w = embed->weight.reshape({10, -1});  // [D, C*P*P]
  for (int64_t row = 0; row < 2; ++row) {
    for (int64_t col = 0; col < 3; ++col) {
      const auto patch =
          pixels[1].slice(1, row * 4, row * 4 + 4).slice(2, col * 4, col * 4 + 4).reshape({-1});
      const auto want = torch::mv(w, patch) + embed->bias;
      EXPECT_LT((tokens[1][row * 3 + col] - want).abs().max().item<float>(), 1e-5) << row << "," << col;
    }
  }
  FLUXVLA_EXPECT_THROW_WITH(embed(torch::randn({1, 3, 9, 8})), InvalidArgument, "[1, 3, 9, 8]");
}

TEST_F(VisionBlocksTest, SiglipNamesAndShapes) {
  VisionTransformer vit(tiny_vit());
  std::set<std::string> names;
  for (const auto& item : vit->named_parameters(true)) names.insert(item.key());
  std::set<std::string> want = {"embeddings.patch_embedding.weight", "embeddings.patch_embedding.bias",
                                "embeddings.position_embedding.weight", "post_layernorm.weight",
                                "post_layernorm.bias"};
  for (const std::string layer : {"encoder.layers.0.", "encoder.layers.1."}) {
    for (const std::string part :
         {"self_attn.q_proj", "self_attn.k_proj", "self_attn.v_proj", "self_attn.out_proj", "layer_norm1",
          "layer_norm2", "mlp.fc1", "mlp.fc2"}) {
      want.insert(layer + part + ".weight");
      want.insert(layer + part + ".bias");
    }
  }
  EXPECT_EQ(names, want);
  EXPECT_EQ(vit->named_parameters(true)["embeddings.position_embedding.weight"].sizes(),
            (std::vector<int64_t>{16, 24}));
  const auto out = vit(torch::randn({2, 3, 16, 16}));
  EXPECT_EQ(out.sizes(), (std::vector<int64_t>{2, 16, 24}));
  FLUXVLA_EXPECT_THROW_WITH(vit(torch::randn({2, 3, 32, 32})), InvalidArgument, "[2, 3, 32, 32]");
}

TEST_F(VisionBlocksTest, SiglipGradientsAreFinite) {
  VisionTransformer vit(tiny_vit());
  vit(torch::randn({1, 3, 16, 16})).pow(2).mean().backward();
  for (const auto& item : vit->named_parameters(true)) {
    ASSERT_TRUE(item.value().grad().defined()) << item.key();
    EXPECT_TRUE(torch::isfinite(item.value().grad()).all().item<bool>()) << item.key();
  }
}

TEST_F(VisionBlocksTest, ResNetLayoutFollowsTorchvision) {
  ResNetOptions o;
  o.stage_channels = {16, 32};
  o.blocks_per_stage = {1, 2};
  o.stem_channels = 16;
  o.norm = ResNetNorm::kGroupNorm;
  o.group_size = 8;
  ResNetEncoder net(o);
  std::set<std::string> names;
  for (const auto& item : net->named_parameters(true)) names.insert(item.key());
  for (const std::string name :
       {"conv1.weight", "bn1.weight", "bn1.bias", "layer1.0.conv1.weight", "layer1.0.bn2.bias",
        "layer2.0.downsample.0.weight", "layer2.0.downsample.1.weight", "layer2.1.conv2.weight"}) {
    EXPECT_TRUE(names.count(name)) << name;
  }
  EXPECT_FALSE(names.count("layer1.0.downsample.0.weight"));  // 16 -> 16, stride 1
  EXPECT_FALSE(names.count("conv1.bias"));
  const auto images = torch::randn({2, 3, 64, 64});
  const auto pooled = net(images);
  EXPECT_EQ(pooled.sizes(), (std::vector<int64_t>{2, 32}));
  pooled.sum().backward();
  for (const auto& item : net->named_parameters(true)) {
    EXPECT_TRUE(torch::isfinite(item.value().grad()).all().item<bool>()) << item.key();
  }
  o.global_pool = false;
  o.norm = ResNetNorm::kBatchNorm;
  ResNetEncoder bn(o);
  EXPECT_EQ(bn(images).sizes(), (std::vector<int64_t>{2, 32, 8, 8}));  // /2 stem, /2 pool, /2 stage 2
  std::set<std::string> buffers;
  for (const auto& item : bn->named_buffers(true)) buffers.insert(item.key());
  EXPECT_TRUE(buffers.count("bn1.running_mean"));
  EXPECT_TRUE(buffers.count("layer2.0.downsample.1.num_batches_tracked"));
  o.group_size = 5;
  o.norm = ResNetNorm::kGroupNorm;
  FLUXVLA_EXPECT_THROW_WITH(ResNetEncoder{o}, InvalidArgument, "group_size 5");
}

}  // namespace
}  // namespace fluxvla::models
