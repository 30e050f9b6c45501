// A small ResNet image encoder (torchvision resnet18 layout, BasicBlocks), as used by ACT /
// Diffusion Policy style heads. Parameter names follow torchvision so its checkpoints map:
//   conv1.weight [C0, in, 7, 7], bn1.*, layerS.B.{conv1, bn1, conv2, bn2}.*,
//   layerS.0.downsample.{0 (1x1 conv), 1 (norm)}.*   (S = 1..num_stages, B = block)
// Normalization (ResNetNorm): BatchNorm2d (torchvision; buffers running_mean, running_var,
// num_batches_tracked) or GroupNorm with channels / group_size groups (Diffusion Policy / LeRobot
// replace BatchNorm by GroupNorm(C/16) for small-batch training; the names stay bn*).
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <vector>

namespace fluxvla::models {

enum class ResNetNorm { kBatchNorm, kGroupNorm };

struct ResNetOptions {
  int64_t in_channels = 3;
  int64_t stem_channels = 64;
  std::vector<int64_t> stage_channels = {64, 128, 256, 512};
  std::vector<int64_t> blocks_per_stage = {2, 2, 2, 2};  // resnet18
  ResNetNorm norm = ResNetNorm::kGroupNorm;
  int64_t group_size = 16;  // GroupNorm: groups = channels / group_size
  bool global_pool = true;  // average over H, W at the end
};

class BasicBlockImpl : public torch::nn::Module {
 public:
  BasicBlockImpl(int64_t in_channels, int64_t out_channels, int64_t stride, const ResNetOptions& options);
  // [B, in, H, W] -> [B, out, H/stride, W/stride].
  torch::Tensor forward(const torch::Tensor& x);

  torch::nn::Conv2d conv1{nullptr}, conv2{nullptr};
  torch::nn::AnyModule bn1, bn2;
  torch::nn::Sequential downsample{nullptr};  // null when shapes match
};
TORCH_MODULE(BasicBlock);

class ResNetEncoderImpl : public torch::nn::Module {
 public:
  explicit ResNetEncoderImpl(const ResNetOptions& options);
  // images [B, in_channels, H, W] float -> [B, C_last] (global_pool) or the feature map
  // [B, C_last, ~H/32, ~W/32] (4 stages: stride 2 stem conv, stride 2 max-pool, stride 2 stages 2..S).
  torch::Tensor forward(const torch::Tensor& images);
  const ResNetOptions& options() const { return options_; }
  int64_t output_channels() const { return options_.stage_channels.back(); }

  torch::nn::Conv2d conv1{nullptr};
  torch::nn::AnyModule bn1;
  std::vector<torch::nn::Sequential> stages;  // registered as layer1 .. layerS

 private:
  ResNetOptions options_;
};
TORCH_MODULE(ResNetEncoder);

}  // namespace fluxvla::models
