// CameraEncoder: the small strided conv encoder the policy families share for cameras —
// 3x3 convs, stride 2, padding 1, ReLU, one per `channels` entry, then a global mean.
// [N, 3, H, W] float -> [N, channels.back()] (N = batch x camera frames).
// Parameters: conv<k>.{weight, bias}.
#pragma once

#include <torch/torch.h>

#include <fmt/format.h>

#include <cstdint>
#include <vector>

namespace fluxvla::models {

class CameraEncoderImpl : public torch::nn::Module {
 public:
  explicit CameraEncoderImpl(const std::vector<int64_t>& channels) {
    int64_t in = 3;
    for (size_t k = 0; k < channels.size(); ++k) {
      convs_.push_back(register_module(
          fmt::format("conv{}", k),
          torch::nn::Conv2d(torch::nn::Conv2dOptions(in, channels[k], 3).stride(2).padding(1))));
      in = channels[k];
    }
    out_features = in;
  }
  torch::Tensor forward(torch::Tensor x) {
    for (auto& c : convs_) x = torch::relu(c->forward(x));
    return x.mean({2, 3});
  }
  int64_t out_features = 3;

 private:
  std::vector<torch::nn::Conv2d> convs_;
};
TORCH_MODULE(CameraEncoder);

}  // namespace fluxvla::models
