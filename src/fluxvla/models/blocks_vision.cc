// Vision building blocks: patch embedding, SigLIP-style vision transformer, small ResNet.
// One translation unit (libtorch compile cost); headers vision.h and resnet.h.
#include <string>

#include "fluxvla/core/array.h"
#include "fluxvla/core/check.h"
#include "fluxvla/models/resnet.h"
#include "fluxvla/models/vision.h"

namespace fluxvla::models {
namespace {

std::string sizes_str(const torch::Tensor& t) {
  const auto sizes = t.sizes();
  return shape_to_string(Shape(sizes.begin(), sizes.end()));
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Patch embedding and SigLIP vision transformer

PatchEmbeddingImpl::PatchEmbeddingImpl(const PatchEmbeddingOptions& options) : options_(options) {
  FLUXVLA_THROW_UNLESS(options.in_channels > 0 && options.patch_size > 0 && options.embed_dim > 0,
                       InvalidArgument,
                       "PatchEmbedding: in_channels = {}, patch_size = {}, embed_dim = {}: must be > 0",
                       options.in_channels, options.patch_size, options.embed_dim);
  // Same initialization as nn.Conv2d (kaiming-uniform with a = sqrt(5)) through a temporary conv.
  torch::nn::Conv2d conv(torch::nn::Conv2dOptions(options.in_channels, options.embed_dim, options.patch_size)
                             .stride(options.patch_size)
                             .bias(options.bias));
  weight = register_parameter("weight", conv->weight.detach().clone());
  if (options.bias) bias = register_parameter("bias", conv->bias.detach().clone());
}

torch::Tensor PatchEmbeddingImpl::forward(const torch::Tensor& pixels) {
  const int64_t p = options_.patch_size;
  FLUXVLA_THROW_UNLESS(pixels.dim() == 4 && pixels.size(1) == options_.in_channels &&
                           pixels.size(2) % p == 0 && pixels.size(3) % p == 0,
                       InvalidArgument,
                       "PatchEmbedding: pixels {} must be [B, {}, H, W] with H, W multiples of {}",
                       sizes_str(pixels), options_.in_channels, p);
  const auto out = torch::conv2d(pixels.to(weight.scalar_type()), weight, bias, {p, p});  // [B, D, H/P, W/P]
  return out.flatten(2).transpose(1, 2);
}

VisionEmbeddingsImpl::VisionEmbeddingsImpl(const VisionTransformerOptions& options) {
  patch_embedding = register_module(
      "patch_embedding", PatchEmbedding(PatchEmbeddingOptions{options.num_channels, options.patch_size,
                                                              options.hidden_size, true}));
  position_embedding =
      register_module("position_embedding", torch::nn::Embedding(options.num_patches(), options.hidden_size));
}

torch::Tensor VisionEmbeddingsImpl::forward(const torch::Tensor& pixels) {
  const auto tokens = patch_embedding(pixels);  // [B, N, D]
  FLUXVLA_THROW_UNLESS(tokens.size(1) == position_embedding->weight.size(0), InvalidArgument,
                       "VisionEmbeddings: {} patches from pixels {}, position embedding has {}",
                       tokens.size(1), sizes_str(pixels), position_embedding->weight.size(0));
  return tokens + position_embedding->weight.unsqueeze(0);
}

VisionEncoderLayerImpl::VisionEncoderLayerImpl(const VisionTransformerOptions& options) {
  const auto ln = torch::nn::LayerNormOptions({options.hidden_size}).eps(options.layer_norm_eps);
  layer_norm1 = register_module("layer_norm1", torch::nn::LayerNorm(ln));
  AttentionOptions attention;
  attention.hidden_size = options.hidden_size;
  attention.num_heads = options.num_heads;
  attention.qkv_bias = true;
  attention.out_bias = true;
  attention.out_proj_name = "out_proj";
  attention.use_rotary = false;
  self_attn = register_module("self_attn", Attention(attention));
  layer_norm2 = register_module("layer_norm2", torch::nn::LayerNorm(ln));
  mlp = register_module("mlp", Mlp(MlpOptions{options.hidden_size, options.intermediate_size,
                                              options.hidden_size, options.activation, true}));
}

torch::Tensor VisionEncoderLayerImpl::forward(const torch::Tensor& x, const torch::Tensor& mask) {
  const auto h = x + self_attn(layer_norm1(x), mask);
  return h + mlp(layer_norm2(h));
}

VisionTransformerImpl::VisionTransformerImpl(const VisionTransformerOptions& options) : options_(options) {
  FLUXVLA_THROW_UNLESS(
      options.image_size > 0 && options.patch_size > 0 && options.image_size % options.patch_size == 0,
      InvalidArgument, "VisionTransformer: image_size {} is not a multiple of patch_size {}",
      options.image_size, options.patch_size);
  FLUXVLA_THROW_UNLESS(options.num_layers > 0, InvalidArgument,
                       "VisionTransformer: num_layers = {}: must be > 0", options.num_layers);
  embeddings = register_module("embeddings", VisionEmbeddings(options));
  encoder = register_module("encoder", std::make_shared<torch::nn::Module>("VisionEncoder"));
  layers = encoder->register_module("layers", torch::nn::ModuleList());
  for (int64_t i = 0; i < options.num_layers; ++i) layers->push_back(VisionEncoderLayer(options));
  post_layernorm = register_module(
      "post_layernorm",
      torch::nn::LayerNorm(torch::nn::LayerNormOptions({options.hidden_size}).eps(options.layer_norm_eps)));
}

torch::Tensor VisionTransformerImpl::forward(const torch::Tensor& pixels) {
  FLUXVLA_THROW_UNLESS(
      pixels.dim() == 4 && pixels.size(2) == options_.image_size && pixels.size(3) == options_.image_size,
      InvalidArgument, "VisionTransformer: pixels {} must be [B, {}, {}, {}]", sizes_str(pixels),
      options_.num_channels, options_.image_size, options_.image_size);
  auto h = embeddings(pixels);
  for (size_t i = 0; i < layers->size(); ++i) h = layers[i]->as<VisionEncoderLayer>()->forward(h);
  return post_layernorm(h);
}

// ---------------------------------------------------------------------------------------------
// ResNet

namespace {

torch::nn::AnyModule make_norm(int64_t channels, const ResNetOptions& options) {
  if (options.norm == ResNetNorm::kBatchNorm) return torch::nn::AnyModule(torch::nn::BatchNorm2d(channels));
  FLUXVLA_THROW_UNLESS(options.group_size > 0 && channels % options.group_size == 0, InvalidArgument,
                       "ResNet: {} channels are not a multiple of group_size {}", channels,
                       options.group_size);
  return torch::nn::AnyModule(torch::nn::GroupNorm(channels / options.group_size, channels));
}

torch::nn::Conv2d conv(int64_t in, int64_t out, int64_t kernel, int64_t stride, int64_t padding) {
  return torch::nn::Conv2d(
      torch::nn::Conv2dOptions(in, out, kernel).stride(stride).padding(padding).bias(false));
}

}  // namespace

BasicBlockImpl::BasicBlockImpl(int64_t in_channels, int64_t out_channels, int64_t stride,
                               const ResNetOptions& options) {
  conv1 = register_module("conv1", conv(in_channels, out_channels, 3, stride, 1));
  bn1 = make_norm(out_channels, options);
  register_module("bn1", bn1.ptr());
  conv2 = register_module("conv2", conv(out_channels, out_channels, 3, 1, 1));
  bn2 = make_norm(out_channels, options);
  register_module("bn2", bn2.ptr());
  if (stride != 1 || in_channels != out_channels) {
    downsample = torch::nn::Sequential();
    downsample->push_back(conv(in_channels, out_channels, 1, stride, 0));
    downsample->push_back(make_norm(out_channels, options));
    register_module("downsample", downsample);
  }
}

torch::Tensor BasicBlockImpl::forward(const torch::Tensor& x) {
  auto out = torch::relu(bn1.forward(conv1(x)));
  out = bn2.forward(conv2(out));
  const auto identity = downsample ? downsample->forward(x) : x;
  return torch::relu(out + identity);
}

ResNetEncoderImpl::ResNetEncoderImpl(const ResNetOptions& options) : options_(options) {
  FLUXVLA_THROW_UNLESS(
      !options.stage_channels.empty() && options.stage_channels.size() == options.blocks_per_stage.size(),
      InvalidArgument, "ResNet: {} stage_channels but {} blocks_per_stage (need the same, >= 1)",
      options.stage_channels.size(), options.blocks_per_stage.size());
  conv1 = register_module("conv1", conv(options.in_channels, options.stem_channels, 7, 2, 3));
  bn1 = make_norm(options.stem_channels, options);
  register_module("bn1", bn1.ptr());
  int64_t channels = options.stem_channels;
  for (size_t s = 0; s < options.stage_channels.size(); ++s) {
    torch::nn::Sequential stage;
    const int64_t out = options.stage_channels[s];
    FLUXVLA_THROW_UNLESS(options.blocks_per_stage[s] > 0, InvalidArgument, "ResNet: stage {} has {} blocks",
                         s + 1, options.blocks_per_stage[s]);
    for (int64_t b = 0; b < options.blocks_per_stage[s]; ++b) {
      const int64_t stride = (b == 0 && s > 0) ? 2 : 1;
      stage->push_back(BasicBlock(b == 0 ? channels : out, out, stride, options));
    }
    channels = out;
    stages.push_back(register_module("layer" + std::to_string(s + 1), stage));
  }
}

torch::Tensor ResNetEncoderImpl::forward(const torch::Tensor& images) {
  FLUXVLA_THROW_UNLESS(images.dim() == 4 && images.size(1) == options_.in_channels, InvalidArgument,
                       "ResNet: images {} must be [B, {}, H, W]", sizes_str(images), options_.in_channels);
  auto h = torch::relu(bn1.forward(conv1(images)));
  h = torch::max_pool2d(h, {3, 3}, {2, 2}, {1, 1});
  for (auto& stage : stages) h = stage->forward(h);
  if (options_.global_pool) h = h.mean({2, 3});
  return h;
}

}  // namespace fluxvla::models
