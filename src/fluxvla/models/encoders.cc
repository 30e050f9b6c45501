#include "fluxvla/models/encoders.h"

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/models/attention_mask.h"
#include "fluxvla/models/decoder.h"
#include "fluxvla/models/resnet.h"
#include "fluxvla/models/vision.h"

namespace fluxvla::models {

enum class TokenPooling { kMean, kGrid };
enum class TextAttention { kBidirectional, kCausal };

}  // namespace fluxvla::models

namespace fluxvla {
template <>
struct EnumTraits<models::TokenPooling> {
  static std::vector<std::pair<models::TokenPooling, std::string_view>> names() {
    return {{models::TokenPooling::kMean, "mean"}, {models::TokenPooling::kGrid, "grid"}};
  }
};
template <>
struct EnumTraits<models::TextAttention> {
  static std::vector<std::pair<models::TextAttention, std::string_view>> names() {
    return {{models::TextAttention::kBidirectional, "bidirectional"},
            {models::TextAttention::kCausal, "causal"}};
  }
};
template <>
struct EnumTraits<models::ResNetNorm> {
  static std::vector<std::pair<models::ResNetNorm, std::string_view>> names() {
    return {{models::ResNetNorm::kGroupNorm, "group"}, {models::ResNetNorm::kBatchNorm, "batch"}};
  }
};
}  // namespace fluxvla

namespace fluxvla::models {
namespace {

void check_positive(const char* name, int64_t v) {
  if (v < 1) throw ConfigError(fmt::format("{}: {} must be >= 1", name, v));
}

// Side length after k stride-2 convs with padding 1 and kernel 3: ceil(n / 2) each.
int64_t after_stride2(int64_t n, size_t k) {
  for (size_t i = 0; i < k; ++i) n = (n + 1) / 2;
  return n;
}

// ---- ConvEncoder ------------------------------------------------------------------------------

struct ConvEncoderOptions {
  std::vector<int64_t> channels = {16, 32};
  TokenPooling pooling = TokenPooling::kMean;
  template <class V>
  void visit(V& v) {
    v.field("channels", &channels, "Output channels of each 3x3 stride-2 conv (ReLU after each).");
    v.field("pooling", &pooling,
            "mean: one token (global average); grid: one token per cell of the last map.");
  }
  void validate() const {
    if (channels.empty()) throw ConfigError("channels: needs at least one conv");
    for (size_t i = 0; i < channels.size(); ++i)
      check_positive(fmt::format("channels[{}]", i).c_str(), channels[i]);
  }
};

class ConvEncoder final : public VisionEncoder {
 public:
  using Options = ConvEncoderOptions;
  ConvEncoder(Options o, const ImageGeometry& g) : o_(std::move(o)) {
    int64_t in = g.channels;
    for (size_t k = 0; k < o_.channels.size(); ++k) {
      convs_.push_back(register_module(
          fmt::format("conv{}", k),
          torch::nn::Conv2d(torch::nn::Conv2dOptions(in, o_.channels[k], 3).stride(2).padding(1))));
      in = o_.channels[k];
    }
    tokens_ = o_.pooling == TokenPooling::kMean
                  ? 1
                  : after_stride2(g.height, o_.channels.size()) * after_stride2(g.width, o_.channels.size());
  }
  torch::Tensor forward(const torch::Tensor& pixels) override {
    torch::Tensor x = pixels;
    for (auto& c : convs_) x = torch::relu(c->forward(x));
    if (o_.pooling == TokenPooling::kMean) return x.mean({2, 3}).unsqueeze(1);
    return x.flatten(2).transpose(1, 2);  // [N, h*w, C]
  }
  int64_t num_tokens() const override { return tokens_; }
  int64_t width() const override { return o_.channels.back(); }

 private:
  Options o_;
  std::vector<torch::nn::Conv2d> convs_;
  int64_t tokens_ = 1;
};

// ---- SiglipVision -----------------------------------------------------------------------------

struct SiglipVisionOptions {
  int64_t patch_size = 8;
  int64_t width = 32;
  int64_t depth = 1;
  int64_t heads = 2;
  int64_t intermediate_size = 0;
  template <class V>
  void visit(V& v) {
    v.field("patch_size", &patch_size, "Patch side (the image side must be a multiple).");
    v.field("width", &width, "Hidden size.");
    v.field("depth", &depth, "Encoder layers.");
    v.field("heads", &heads, "Attention heads (width must be a multiple).");
    v.field("intermediate_size", &intermediate_size, "MLP hidden size (0: 4 x width).");
  }
  void validate() const {
    check_positive("patch_size", patch_size);
    check_positive("width", width);
    check_positive("depth", depth);
    check_positive("heads", heads);
    if (width % heads != 0)
      throw ConfigError(fmt::format("width {} must be a multiple of heads {}", width, heads));
    if (intermediate_size < 0) throw ConfigError("intermediate_size: must be >= 0");
  }
};

class SiglipVision final : public VisionEncoder {
 public:
  using Options = SiglipVisionOptions;
  SiglipVision(Options o, const ImageGeometry& g) : o_(std::move(o)) {
    if (g.height != g.width || g.height % o_.patch_size != 0) {
      throw ConfigError(fmt::format(
          "SiglipVision: images are {}x{}; it needs square images with a side that patch_size {} divides "
          "(add or change data ResizeImages, or change patch_size)",
          g.height, g.width, o_.patch_size));
    }
    VisionTransformerOptions vo;
    vo.hidden_size = o_.width;
    vo.intermediate_size = o_.intermediate_size > 0 ? o_.intermediate_size : 4 * o_.width;
    vo.num_layers = o_.depth;
    vo.num_heads = o_.heads;
    vo.num_channels = g.channels;
    vo.image_size = g.height;
    vo.patch_size = o_.patch_size;
    tower_ = register_module("tower", VisionTransformer(vo));
    tokens_ = vo.num_patches();
  }
  torch::Tensor forward(const torch::Tensor& pixels) override { return tower_->forward(pixels); }
  int64_t num_tokens() const override { return tokens_; }
  int64_t width() const override { return o_.width; }

 private:
  Options o_;
  VisionTransformer tower_{nullptr};
  int64_t tokens_ = 0;
};

// ---- ResNetVision -----------------------------------------------------------------------------

struct ResNetVisionOptions {
  int64_t stem_channels = 32;
  std::vector<int64_t> stage_channels = {32, 64};
  std::vector<int64_t> blocks_per_stage = {1, 1};
  ResNetNorm norm = ResNetNorm::kGroupNorm;
  int64_t group_size = 16;
  TokenPooling pooling = TokenPooling::kMean;
  template <class V>
  void visit(V& v) {
    v.field("stem_channels", &stem_channels, "Channels of the 7x7 stride-2 stem conv.");
    v.field("stage_channels", &stage_channels, "Channels per stage (resnet18: [64, 128, 256, 512]).");
    v.field("blocks_per_stage", &blocks_per_stage, "BasicBlocks per stage (resnet18: [2, 2, 2, 2]).");
    v.field("norm", &norm, "group (GroupNorm, channels / group_size groups; Diffusion Policy) or batch.");
    v.field("group_size", &group_size, "GroupNorm channels per group.");
    v.field("pooling", &pooling, "mean: one token; grid: one token per cell of the last feature map.");
  }
  void validate() const {
    check_positive("stem_channels", stem_channels);
    if (stage_channels.empty() || stage_channels.size() != blocks_per_stage.size())
      throw ConfigError("stage_channels and blocks_per_stage: one entry per stage, at least one stage");
    for (size_t i = 0; i < stage_channels.size(); ++i) {
      check_positive(fmt::format("stage_channels[{}]", i).c_str(), stage_channels[i]);
      check_positive(fmt::format("blocks_per_stage[{}]", i).c_str(), blocks_per_stage[i]);
    }
    check_positive("group_size", group_size);
  }
};

class ResNetVision final : public VisionEncoder {
 public:
  using Options = ResNetVisionOptions;
  ResNetVision(Options o, const ImageGeometry& g) : o_(std::move(o)) {
    ResNetOptions ro;
    ro.in_channels = g.channels;
    ro.stem_channels = o_.stem_channels;
    ro.stage_channels = o_.stage_channels;
    ro.blocks_per_stage = o_.blocks_per_stage;
    ro.norm = o_.norm;
    ro.group_size = o_.group_size;
    ro.global_pool = o_.pooling == TokenPooling::kMean;
    tower_ = register_module("tower", ResNetEncoder(ro));
    if (o_.pooling == TokenPooling::kGrid) {
      torch::NoGradGuard no_grad;  // the grid size, from one probe (strides of stem, pool, stages)
      const bool was_training = tower_->is_training();
      tower_->eval();
      tokens_ = tower_->forward(torch::zeros({1, g.channels, g.height, g.width})).flatten(2).size(2);
      tower_->train(was_training);
    }
  }
  torch::Tensor forward(const torch::Tensor& pixels) override {
    const torch::Tensor f = tower_->forward(pixels);
    return o_.pooling == TokenPooling::kMean ? f.unsqueeze(1) : f.flatten(2).transpose(1, 2);
  }
  int64_t num_tokens() const override { return tokens_; }
  int64_t width() const override { return o_.stage_channels.back(); }

 private:
  Options o_;
  ResNetEncoder tower_{nullptr};
  int64_t tokens_ = 1;
};

// ---- TokenEmbedding ---------------------------------------------------------------------------

struct TokenEmbeddingOptions {
  int64_t width = 0;
  bool learned_positions = true;
  template <class V>
  void visit(V& v) {
    v.field("width", &width, "Embedding size (0: the owner's width).");
    v.field("learned_positions", &learned_positions, "Add a learned position embedding per prompt position.");
  }
  void validate() const {
    if (width < 0) throw ConfigError("width: must be >= 0");
  }
};

class TokenEmbedding final : public TextEncoder {
 public:
  using Options = TokenEmbeddingOptions;
  TokenEmbedding(Options o, const TextGeometry& g) : width_(o.width > 0 ? o.width : g.owner_width) {
    if (g.vocab_size < 1 || width_ < 1) {
      throw ConfigError(
          fmt::format("TokenEmbedding: vocabulary {} and width {} must be >= 1", g.vocab_size, width_));
    }
    embedding_ = register_module("token_embedding", torch::nn::Embedding(g.vocab_size, width_));
    if (o.learned_positions) {
      position_ = register_parameter("token_position",
                                     torch::randn({std::max<int64_t>(1, g.max_length), width_}) * 0.02);
    }
  }
  torch::Tensor forward(const torch::Tensor& ids, const torch::Tensor&) override {
    torch::Tensor e = embedding_->forward(ids);
    if (position_.defined()) e = e + position_.narrow(0, 0, ids.size(1)).unsqueeze(0);
    return e;
  }
  int64_t width() const override { return width_; }

 private:
  int64_t width_;
  torch::nn::Embedding embedding_{nullptr};
  torch::Tensor position_;
};

// ---- TransformerTextEncoder -------------------------------------------------------------------

struct TransformerTextEncoderOptions {
  std::string decoder_family = "gemma";
  int64_t width = 0;
  int64_t depth = 2;
  int64_t heads = 4;
  int64_t kv_heads = 0;
  int64_t head_dim = 0;
  int64_t intermediate_size = 0;
  TextAttention attention = TextAttention::kBidirectional;
  template <class V>
  void visit(V& v) {
    v.field("decoder_family", &decoder_family, "Layer convention: gemma | llama | qwen2.");
    v.field("width", &width, "Hidden size (0: the owner's width).");
    v.field("depth", &depth, "Layers.");
    v.field("heads", &heads, "Attention heads.");
    v.field("kv_heads", &kv_heads, "Key / value heads (0: heads).");
    v.field("head_dim", &head_dim, "Head size (0: width / heads).");
    v.field("intermediate_size", &intermediate_size, "Gated-MLP size (0: 4 x width).");
    v.field("attention", &attention,
            "bidirectional (an encoder) or causal (a language model's prompt pass).");
  }
  void validate() const {
    decoder_family_option(decoder_family);
    check_positive("depth", depth);
    check_positive("heads", heads);
    if (width < 0 || kv_heads < 0 || head_dim < 0 || intermediate_size < 0)
      throw ConfigError("width, kv_heads, head_dim, intermediate_size: must be >= 0");
  }
};

class TransformerTextEncoder final : public TextEncoder {
 public:
  using Options = TransformerTextEncoderOptions;
  TransformerTextEncoder(Options o, const TextGeometry& g) : o_(std::move(o)) {
    width_ = o_.width > 0 ? o_.width : g.owner_width;
    if (g.vocab_size < 1 || width_ < 1 || width_ % o_.heads != 0) {
      throw ConfigError(
          fmt::format("TransformerTextEncoder: vocabulary {} >= 1 and width {} a multiple of heads {}",
                      g.vocab_size, width_, o_.heads));
    }
    DecoderModelOptions dm;
    dm.vocab_size = g.vocab_size;
    dm.num_layers = o_.depth;
    dm.layer.hidden_size = width_;
    dm.layer.intermediate_size = o_.intermediate_size > 0 ? o_.intermediate_size : 4 * width_;
    dm.layer.num_heads = o_.heads;
    dm.layer.num_kv_heads = o_.kv_heads;
    dm.layer.head_dim = o_.head_dim;
    dm.apply_family(decoder_family_option(o_.decoder_family));
    decoder_ = register_module("decoder", DecoderModel(dm));
  }
  torch::Tensor forward(const torch::Tensor& ids, const torch::Tensor& mask) override {
    const int64_t b = ids.size(0), l = ids.size(1);
    const torch::Tensor valid = mask.defined() ? mask.to(torch::kBool) : torch::ones({b, l}, torch::kBool);
    AttentionMaskOptions mo;
    mo.pattern =
        o_.attention == TextAttention::kCausal ? AttentionPattern::kCausal : AttentionPattern::kBidirectional;
    const torch::Tensor m = make_attention_mask(valid, b, l, l, mo);
    return decoder_->forward(decoder_->embed(ids), m, positions_from_valid(valid));
  }
  int64_t width() const override { return width_; }

 private:
  Options o_;
  int64_t width_ = 0;
  DecoderModel decoder_{nullptr};
};

}  // namespace

void register_encoders(Registry& registry) {
  registry.declare_category<VisionEncoder>(
      "Camera encoders of the policy families: pixels [N, 3, H, W] -> tokens [N, T, D].", "models");
  registry.declare_category<TextEncoder>("Prompt encoders: ids [B, L] + mask -> [B, L, D].", "models");
  registry.add<VisionEncoder, ConvEncoder>("ConvEncoder",
                                           "Strided 3x3 conv stack; one pooled token or a grid of tokens.");
  registry.add<VisionEncoder, SiglipVision>(
      "SiglipVision", "SigLIP ViT (HF SiglipVisionTransformer layout): one token per patch.");
  registry.add<VisionEncoder, ResNetVision>(
      "ResNetVision", "torchvision-layout ResNet (GroupNorm default); pooled or grid tokens.");
  registry.add<TextEncoder, TokenEmbedding>("TokenEmbedding", "Token embedding + learned positions.");
  registry.add<TextEncoder, TransformerTextEncoder>(
      "TransformerTextEncoder",
      "A small Gemma / Llama / Qwen2 transformer over the prompt (padding masked).");
}

}  // namespace fluxvla::models
