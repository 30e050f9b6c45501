// Transformer blocks: masks, rotary invariants, GQA, KV cache equivalence, norms, time embedding,
// gradients, HF parameter names. HF parity lives in tests/interop/test_models_parity.py.
#include <torch/torch.h>

#include <cmath>
#include <numbers>
#include <set>
#include <string>
#include <vector>

#include "fluxvla/models/attention.h"
#include "fluxvla/models/attention_mask.h"
#include "fluxvla/models/decoder.h"
#include "fluxvla/models/norm.h"
#include "fluxvla/models/rotary.h"
#include "fluxvla/models/time_embedding.h"
#include "test_support.h"

namespace fluxvla::models {
namespace {

class ModelBlocksTest : public testing::FluxvlaTest {
 protected:
  void SetUp() override {
    FluxvlaTest::SetUp();
    torch::manual_seed(trace_seed(kSeed));
  }
  static constexpr uint64_t kSeed = 1234;
};

double max_abs_diff(const torch::Tensor& a, const torch::Tensor& b) {
  return (a.to(torch::kFloat64) - b.to(torch::kFloat64)).abs().max().item<double>();
}

std::set<std::string> parameter_names(const torch::nn::Module& module) {
  std::set<std::string> out;
  for (const auto& item : module.named_parameters(true)) out.insert(item.key());
  return out;
}

DecoderModelOptions tiny_decoder(DecoderFamily family, int64_t num_kv_heads) {
  DecoderModelOptions o;
  o.vocab_size = 50;
  o.num_layers = 2;
  o.layer.hidden_size = 32;
  o.layer.intermediate_size = 48;
  o.layer.num_heads = 4;
  o.layer.num_kv_heads = num_kv_heads;
  o.layer.head_dim = 8;
  o.apply_family(family);
  return o;
}

// Non-trivial norm weights (Gemma's start at 0 = identity scale).
void randomize_norms(torch::nn::Module& module) {
  torch::NoGradGuard no_grad;
  for (auto& item : module.named_parameters(true)) {
    if (item.key().find("norm") != std::string::npos) item.value().normal_(0.0, 0.3);
  }
}

// --- masks ------------------------------------------------------------------------------------

TEST_F(ModelBlocksTest, CausalMaskIsLowerTriangular) {
  const auto mask = make_attention_mask({}, 2, 5, 5, {AttentionPattern::kCausal});
  ASSERT_EQ(mask.sizes(), (std::vector<int64_t>{2, 5, 5}));
  EXPECT_TRUE(mask.equal(torch::ones({5, 5}, torch::kBool).tril().unsqueeze(0).expand({2, 5, 5})));
}

TEST_F(ModelBlocksTest, PaddingMasksKeysOnly) {
  const auto padding = torch::tensor({{1, 1, 1, 0}, {1, 1, 1, 1}}, torch::kInt64);
  const auto bidir = make_attention_mask(padding, 0, 4, 4, {AttentionPattern::kBidirectional});
  for (int64_t i = 0; i < 4; ++i) {
    for (int64_t j = 0; j < 4; ++j) {
      EXPECT_EQ(bidir[0][i][j].item<bool>(), j < 3) << i << "," << j;
      EXPECT_TRUE(bidir[1][i][j].item<bool>());
    }
  }
  const auto causal = make_attention_mask(padding, 0, 4, 4, {AttentionPattern::kCausal});
  EXPECT_FALSE(causal[0][3][3].item<bool>());
  EXPECT_TRUE(causal[0][3][2].item<bool>());
  EXPECT_TRUE(causal[1][3][3].item<bool>());
}

TEST_F(ModelBlocksTest, BlockCausalPrefixAndSuffix) {
  // Prefix of 3 bidirectional; suffix of 3, causal.
  AttentionMaskOptions options{AttentionPattern::kPrefix, 3, true};
  const auto m = make_attention_mask({}, 1, 6, 6, options)[0];
  for (int64_t i = 0; i < 6; ++i) {
    for (int64_t j = 0; j < 6; ++j) {
      const bool want = i < 3 ? j < 3 : j <= i;
      EXPECT_EQ(m[i][j].item<bool>(), want) << "causal suffix " << i << "," << j;
    }
  }
  // Bidirectional suffix block (pi0's action tokens among themselves).
  options.suffix_causal = false;
  const auto b = make_attention_mask({}, 1, 6, 6, options)[0];
  for (int64_t i = 0; i < 6; ++i) {
    for (int64_t j = 0; j < 6; ++j) EXPECT_EQ(b[i][j].item<bool>(), i < 3 ? j < 3 : true) << i << "," << j;
  }
}

TEST_F(ModelBlocksTest, BlockFormMatchesPi0Layout) {
  // [img img lang | state | act act act]: ar = [0 0 0 1 1 0 0].
  const auto starts = torch::tensor({0, 0, 0, 1, 1, 0, 0}, torch::kInt64);
  const auto m = make_block_attention_mask({}, starts, 7)[0];
  const auto allowed = [](int64_t i, int64_t j) {
    const int block[7] = {0, 0, 0, 1, 2, 2, 2};
    return block[j] <= block[i];
  };
  for (int64_t i = 0; i < 7; ++i) {
    for (int64_t j = 0; j < 7; ++j) EXPECT_EQ(m[i][j].item<bool>(), allowed(i, j)) << i << "," << j;
  }
}

TEST_F(ModelBlocksTest, QueryWindowIsTheLastRowsOfTheFullMask) {
  const auto padding = torch::tensor({{1, 1, 0, 1, 1, 1}}, torch::kBool);
  for (const auto pattern :
       {AttentionPattern::kCausal, AttentionPattern::kBidirectional, AttentionPattern::kPrefix}) {
    const AttentionMaskOptions options{pattern, 2, true};
    const auto full = make_attention_mask(padding, 0, 6, 6, options);
    const auto last = make_attention_mask(padding, 0, 6, 2, options);
    EXPECT_TRUE(last.equal(full.slice(1, 4, 6)));
  }
}

TEST_F(ModelBlocksTest, MaskRejectsBadArguments) {
  FLUXVLA_EXPECT_THROW_WITH(make_attention_mask({}, 1, 4, 4, {AttentionPattern::kPrefix, 5, true}),
                            InvalidArgument, "prefix_length 5");
  FLUXVLA_EXPECT_THROW_WITH(make_attention_mask(torch::ones({2, 3}), 0, 4, 4, {}), InvalidArgument, "[2, 3]");
  FLUXVLA_EXPECT_THROW_WITH(make_attention_mask({}, 1, 4, 5, {}), InvalidArgument, "query_length 5");
}

TEST_F(ModelBlocksTest, BiasIsZeroOrLowest) {
  const auto mask = make_attention_mask({}, 1, 3, 3, {AttentionPattern::kCausal});
  const auto bias = attention_bias_from_mask(mask, torch::kFloat32);
  ASSERT_EQ(bias.sizes(), (std::vector<int64_t>{1, 1, 3, 3}));
  EXPECT_EQ(bias[0][0][0][0].item<float>(), 0.0f);
  EXPECT_EQ(bias[0][0][0][1].item<float>(), std::numeric_limits<float>::lowest());
}

// --- rotary -----------------------------------------------------------------------------------

TEST_F(ModelBlocksTest, RotaryPreservesNormAndIsIdentityAtZero) {
  RotaryEmbedding rope({16, 10000.0});
  const auto x = torch::randn({2, 3, 5, 16});
  const auto positions = torch::arange(5).unsqueeze(0).expand({2, 5}) * 7;
  const auto [cos, sin] = rope.cos_sin(positions, torch::kFloat32);
  const auto y = apply_rotary(x, cos, sin);
  // Pairs (k, k + 8) are rotated: their 2-norm is kept.
  const auto pair_norm = [](const torch::Tensor& t) {
    return (t.slice(-1, 0, 8).pow(2) + t.slice(-1, 8, 16).pow(2)).sqrt();
  };
  EXPECT_LT(max_abs_diff(pair_norm(x), pair_norm(y)), 1e-5);
  EXPECT_LT(max_abs_diff(x.select(2, 0), y.select(2, 0)), 1e-7);  // position 0
  EXPECT_TRUE(rotate_half(rotate_half(x)).equal(-x));
}

TEST_F(ModelBlocksTest, RotaryScoresDependOnRelativePositionOnly) {
  RotaryEmbedding rope({8, 500.0});
  const auto q = torch::randn({1, 1, 1, 8}, torch::kFloat64);
  const auto k = torch::randn({1, 1, 1, 8}, torch::kFloat64);
  const auto score = [&](int64_t pq, int64_t pk) {
    const auto [cq, sq] = rope.cos_sin(torch::full({1, 1}, pq, torch::kInt64), torch::kFloat64);
    const auto [ck, sk] = rope.cos_sin(torch::full({1, 1}, pk, torch::kInt64), torch::kFloat64);
    return (apply_rotary(q, cq, sq) * apply_rotary(k, ck, sk)).sum().item<double>();
  };
  EXPECT_NEAR(score(5, 3), score(12, 10), 1e-4);
  EXPECT_NEAR(score(40, 1), score(39, 0), 1e-4);
  EXPECT_GT(std::abs(score(5, 3) - score(5, 4)), 1e-6);  // not trivially constant
}

TEST_F(ModelBlocksTest, RotaryInverseFrequenciesFollowTheta) {
  RotaryEmbedding rope({8, 10000.0});
  const auto inv = rope.inv_freq();
  ASSERT_EQ(inv.numel(), 4);
  for (int64_t k = 0; k < 4; ++k) EXPECT_NEAR(inv[k].item<float>(), std::pow(10000.0, -2.0 * k / 8.0), 1e-7);
}

// --- attention --------------------------------------------------------------------------------

// GQA with Hkv kv heads equals MHA whose k/v projections repeat each kv head H/Hkv times.
void expect_gqa_matches_repeated_mha(int64_t num_kv_heads) {
  AttentionOptions o;
  o.hidden_size = 32;
  o.num_heads = 4;
  o.num_kv_heads = num_kv_heads;
  o.head_dim = 8;
  o.qkv_bias = true;
  Attention gqa(o);
  AttentionOptions full_options = o;
  full_options.num_kv_heads = 4;
  Attention mha(full_options);
  const int64_t rep = 4 / num_kv_heads;
  {
    torch::NoGradGuard no_grad;
    const auto repeat_rows = [&](const torch::Tensor& w) {  // [Hkv*Dh, ...] -> [H*Dh, ...]
      auto shape = w.sizes().vec();
      auto heads = w.reshape({num_kv_heads, 8, -1}).repeat_interleave(rep, 0);
      shape[0] = 4 * 8;
      return heads.reshape(shape);
    };
    mha->q_proj->weight.copy_(gqa->q_proj->weight);
    mha->q_proj->bias.copy_(gqa->q_proj->bias);
    mha->k_proj->weight.copy_(repeat_rows(gqa->k_proj->weight));
    mha->k_proj->bias.copy_(repeat_rows(gqa->k_proj->bias.unsqueeze(1)).squeeze(1));
    mha->v_proj->weight.copy_(repeat_rows(gqa->v_proj->weight));
    mha->v_proj->bias.copy_(repeat_rows(gqa->v_proj->bias.unsqueeze(1)).squeeze(1));
    mha->out_proj->weight.copy_(gqa->out_proj->weight);
  }
  const auto x = torch::randn({2, 6, 32});
  const auto mask = make_attention_mask(torch::tensor({{1, 1, 1, 1, 1, 0}, {1, 1, 1, 1, 1, 1}}), 0, 6, 6,
                                        {AttentionPattern::kCausal});
  EXPECT_EQ(gqa->k_proj->weight.size(0), num_kv_heads * 8);
  EXPECT_LT(max_abs_diff(gqa(x, mask), mha(x, mask)), 1e-6) << "num_kv_heads " << num_kv_heads;
}

TEST_F(ModelBlocksTest, GroupedQueryAttentionWithOneKvHead) { expect_gqa_matches_repeated_mha(1); }
TEST_F(ModelBlocksTest, GroupedQueryAttentionWithTwoKvHeads) { expect_gqa_matches_repeated_mha(2); }

TEST_F(ModelBlocksTest, AttentionMatchesNaiveSoftmaxPerHead) {
  const auto q = torch::randn({1, 2, 3, 4}, torch::kFloat64);
  const auto k = torch::randn({1, 2, 5, 4}, torch::kFloat64);
  const auto v = torch::randn({1, 2, 5, 4}, torch::kFloat64);
  const auto out = dot_product_attention(q, k, v, {}, 0.5);
  for (int64_t h = 0; h < 2; ++h) {
    const auto w = torch::softmax(torch::mm(q[0][h], k[0][h].t()) * 0.5, 1);
    EXPECT_LT(max_abs_diff(out[0][h], torch::mm(w, v[0][h])), 1e-12);
  }
}

TEST_F(ModelBlocksTest, AttentionRejectsBadShapes) {
  AttentionOptions o;
  o.hidden_size = 16;
  o.num_heads = 4;
  o.num_kv_heads = 3;
  FLUXVLA_EXPECT_THROW_WITH(Attention{o}, InvalidArgument, "num_kv_heads 3");
  o.num_kv_heads = 2;
  Attention attention(o);
  FLUXVLA_EXPECT_THROW_WITH(attention(torch::randn({1, 3, 10})), InvalidArgument, "[1, 3, 10]");
  FLUXVLA_EXPECT_THROW_WITH(attention(torch::randn({1, 3, 16}), torch::ones({1, 3, 4}, torch::kBool)),
                            InvalidArgument, "mask [1, 3, 4]");
}

// --- KV cache ---------------------------------------------------------------------------------

TEST_F(ModelBlocksTest, KvCacheCausalPrefixThenSuffixEqualsFullForward) {
  for (const auto family : {DecoderFamily::kLlama, DecoderFamily::kGemma, DecoderFamily::kQwen2}) {
    DecoderModel model(tiny_decoder(family, 2));
    randomize_norms(*model);
    torch::NoGradGuard no_grad;
    const auto ids = torch::randint(0, 50, {2, 9}, torch::kInt64);
    const auto x = model->embed(ids);
    const auto full = model->forward(x);  // causal
    KVCache cache(2);
    const auto prefix = model->forward(x.slice(1, 0, 5), {}, {}, &cache);
    EXPECT_EQ(cache.length(), 5);
    const auto step1 = model->forward(x.slice(1, 5, 8), {}, {}, &cache);
    const auto step2 = model->forward(x.slice(1, 8, 9), {}, {}, &cache);
    EXPECT_EQ(cache.length(1), 9);
    const auto cached = torch::cat({prefix, step1, step2}, 1);
    EXPECT_LT(max_abs_diff(full, cached), 1e-5) << "family " << static_cast<int>(family);
  }
}

TEST_F(ModelBlocksTest, KvCacheReadOnlySuffixEqualsBlockCausalFullForward) {
  // pi0: prefix (bidirectional) computed once; the suffix attends to the cached prefix and
  // bidirectionally to itself; the cache is reused unchanged by every suffix pass.
  DecoderModel model(tiny_decoder(DecoderFamily::kGemma, 1));
  randomize_norms(*model);
  torch::NoGradGuard no_grad;
  const int64_t p = 6, s = 4;
  const auto x = torch::randn({2, p + s, 32});
  const auto padding = torch::ones({2, p + s}, torch::kBool);
  padding[1][4] = false;  // a padded prefix token (e.g. short prompt)
  padding[1][5] = false;
  const AttentionMaskOptions pattern{AttentionPattern::kPrefix, p, false};
  const auto full = model->forward(x, make_attention_mask(padding, 0, p + s, p + s, pattern));

  KVCache cache(2);
  const auto prefix_padding = padding.slice(1, 0, p);
  model->forward(x.slice(1, 0, p),
                 make_attention_mask(prefix_padding, 0, p, p, {AttentionPattern::kBidirectional}), {},
                 &cache);
  cache.set_mode(KVCacheMode::kReadOnly);
  const auto suffix_mask = make_attention_mask(padding, 0, p + s, s, pattern);
  const auto suffix = model->forward(x.slice(1, p, p + s), suffix_mask, {}, &cache);
  EXPECT_EQ(cache.length(), p);
  const auto again = model->forward(x.slice(1, p, p + s), suffix_mask, {}, &cache);
  EXPECT_TRUE(suffix.equal(again));
  EXPECT_LT(max_abs_diff(full.slice(1, p, p + s), suffix), 1e-5);
  // Valid prefix rows match too.
  const auto full_prefix = full.slice(1, 0, p);
  EXPECT_LT(max_abs_diff(
                full_prefix[0],
                model->forward(x.slice(1, 0, p), make_attention_mask(prefix_padding, 0, p, p,
                                                                     {AttentionPattern::kBidirectional}))[0]),
            1e-5);
}

TEST_F(ModelBlocksTest, KvCacheRejectsMismatches) {
  KVCache cache(2);
  FLUXVLA_EXPECT_THROW_WITH(cache.length(2), InvalidArgument, "layer 2");
  cache.update(0, torch::zeros({1, 2, 3, 4}), torch::zeros({1, 2, 3, 4}));
  FLUXVLA_EXPECT_THROW_WITH(cache.update(0, torch::zeros({1, 1, 3, 4}), torch::zeros({1, 1, 3, 4})),
                            InvalidArgument, "[1, 1, 3, 4]", "[1, 2, 3, 4]");
  DecoderModel model(tiny_decoder(DecoderFamily::kLlama, 4));
  KVCache wrong(3);
  FLUXVLA_EXPECT_THROW_WITH(model->forward(torch::zeros({1, 2, 32}), {}, {}, &wrong), InvalidArgument,
                            "3 layers");
}

// --- norms ------------------------------------------------------------------------------------

TEST_F(ModelBlocksTest, RmsNormConventions) {
  const auto x = torch::randn({3, 4, 16});
  RMSNorm llama(RMSNormOptions{16, 1e-6, RMSNormScale::kWeight});
  RMSNorm gemma(RMSNormOptions{16, 1e-6, RMSNormScale::kOnePlusWeight});
  const auto plain = rms_normalize(x, 1e-6);
  EXPECT_LT(max_abs_diff(llama(x), plain), 1e-7);  // weight starts at 1
  EXPECT_LT(max_abs_diff(gemma(x), plain), 1e-7);  // weight starts at 0
  {
    torch::NoGradGuard no_grad;
    gemma->weight.normal_();
    llama->weight.copy_(gemma->weight + 1);
  }
  EXPECT_LT(max_abs_diff(llama(x), gemma(x)), 1e-6);
  const auto rms = plain.pow(2).mean(-1).sqrt();
  EXPECT_LT(max_abs_diff(rms, torch::ones_like(rms)), 1e-4);
}

TEST_F(ModelBlocksTest, AdaptiveNormStartsAsPlainNorm) {
  const auto x = torch::randn({2, 5, 16});
  const auto cond = torch::randn({2, 8});
  AdaptiveNorm rms(AdaptiveNormOptions{16, 8, NormKind::kRMSNorm, 1e-6, true, Activation::kIdentity, true});
  const auto out = rms(x, cond);
  EXPECT_LT(max_abs_diff(out.x, rms_normalize(x, 1e-6)), 1e-7);
  ASSERT_TRUE(out.gate.defined());
  EXPECT_EQ(out.gate.sizes(), (std::vector<int64_t>{2, 1, 16}));
  EXPECT_EQ(out.gate.abs().max().item<float>(), 0.0f);

  AdaptiveNorm ln(AdaptiveNormOptions{16, 8, NormKind::kLayerNorm, 1e-5, false, Activation::kSilu, false});
  {
    torch::NoGradGuard no_grad;
    ln->linear->bias.zero_();  // random weights, zero bias: zero conditioning = plain norm
  }
  const auto plain_ln = torch::layer_norm(x, {16}, {}, {}, 1e-5);
  EXPECT_LT(max_abs_diff(ln(x, torch::zeros({2, 8})).x, plain_ln), 1e-6);
  EXPECT_GT(max_abs_diff(ln(x, cond).x, plain_ln), 1e-3);  // conditioning does modulate
  EXPECT_FALSE(ln(x, cond).gate.defined());
  // Order scale, shift: with scale = a, shift = b everywhere: norm(x) * (1 + a) + b.
  {
    torch::NoGradGuard no_grad;
    ln->linear->weight.zero_();
    ln->linear->bias.slice(0, 0, 16).fill_(0.5);
    ln->linear->bias.slice(0, 16, 32).fill_(-2.0);
  }
  EXPECT_LT(max_abs_diff(ln(x, cond).x, plain_ln * 1.5 - 2.0), 1e-5);
}

// --- time embedding ---------------------------------------------------------------------------

TEST_F(ModelBlocksTest, SinusoidalEmbeddingPi0Convention) {
  const auto t = torch::tensor({0.0, 0.25, 1.0}, torch::kFloat32);
  const int64_t dim = 8, half = 4;
  const auto emb = sinusoidal_embedding(t, SinusoidalEmbeddingOptions::pi0(dim));
  ASSERT_EQ(emb.sizes(), (std::vector<int64_t>{3, 8}));
  for (int64_t b = 0; b < 3; ++b) {
    for (int64_t k = 0; k < half; ++k) {
      // period = min * (max / min)^(k / (half - 1)), openpi posemb_sincos.
      const double period = 4e-3 * std::pow(4.0 / 4e-3, static_cast<double>(k) / (half - 1));
      const double arg = t[b].item<double>() * 2 * std::numbers::pi / period;
      EXPECT_NEAR(emb[b][k].item<float>(), std::sin(arg), 1e-6);
      EXPECT_NEAR(emb[b][k + half].item<float>(), std::cos(arg), 1e-6);
    }
  }
}

TEST_F(ModelBlocksTest, SinusoidalEmbeddingDiffusersConvention) {
  const auto t = torch::tensor({3, 999}, torch::kInt64);
  const int64_t dim = 6, half = 3;
  const auto emb = sinusoidal_embedding(t, SinusoidalEmbeddingOptions::diffusers(dim, true, 1.0));
  for (int64_t b = 0; b < 2; ++b) {
    for (int64_t k = 0; k < half; ++k) {
      const double arg = t[b].item<double>() * std::exp(-std::log(10000.0) * k / (half - 1.0));
      EXPECT_NEAR(emb[b][k].item<float>(), std::cos(arg), 1e-6);  // flip_sin_to_cos: [cos, sin]
      EXPECT_NEAR(emb[b][k + half].item<float>(), std::sin(arg), 1e-6);
    }
  }
  FLUXVLA_EXPECT_THROW_WITH(sinusoidal_embedding(t, SinusoidalEmbeddingOptions::pi0(7)), InvalidArgument,
                            "dim = 7");
}

// --- gradients and names ----------------------------------------------------------------------

TEST_F(ModelBlocksTest, GradientsThroughADecoderLayerAreFiniteAndMatchFiniteDifferences) {
  DecoderLayerOptions o;
  o.hidden_size = 16;
  o.intermediate_size = 24;
  o.num_heads = 4;
  o.num_kv_heads = 2;
  o.apply_family(DecoderFamily::kGemma);
  DecoderLayer layer(o);
  layer->to(torch::kFloat64);
  randomize_norms(*layer);
  const auto x = torch::randn({2, 5, 16}, torch::kFloat64).requires_grad_(true);
  const auto mask = make_attention_mask({}, 2, 5, 5, {AttentionPattern::kPrefix, 2, true});
  const auto loss = layer(x, mask).pow(2).sum();
  loss.backward();
  for (const auto& item : layer->named_parameters(true)) {
    ASSERT_TRUE(item.value().grad().defined()) << item.key();
    EXPECT_TRUE(torch::isfinite(item.value().grad()).all().item<bool>()) << item.key();
    EXPECT_GT(item.value().grad().abs().sum().item<double>(), 0.0) << item.key();
  }
  // Central differences on a few input entries.
  torch::NoGradGuard no_grad;
  const double h = 1e-6;
  for (const auto& index : std::vector<std::vector<int64_t>>{{0, 0, 0}, {1, 4, 7}, {0, 2, 15}}) {
    auto xp = x.detach().clone();
    auto xm = x.detach().clone();
    xp[index[0]][index[1]][index[2]] += h;
    xm[index[0]][index[1]][index[2]] -= h;
    const double numeric =
        (layer(xp, mask).pow(2).sum() - layer(xm, mask).pow(2).sum()).item<double>() / (2 * h);
    const double analytic = x.grad()[index[0]][index[1]][index[2]].item<double>();
    EXPECT_NEAR(numeric, analytic, 1e-5 * std::max(1.0, std::abs(analytic)));
  }
}

TEST_F(ModelBlocksTest, DecoderParameterNamesFollowHf) {
  DecoderModel qwen(tiny_decoder(DecoderFamily::kQwen2, 2));
  const std::set<std::string> want_layer = {
      "self_attn.q_proj.weight", "self_attn.q_proj.bias",   "self_attn.k_proj.weight",
      "self_attn.k_proj.bias",   "self_attn.v_proj.weight", "self_attn.v_proj.bias",
      "self_attn.o_proj.weight", "mlp.gate_proj.weight",    "mlp.up_proj.weight",
      "mlp.down_proj.weight",    "input_layernorm.weight",  "post_attention_layernorm.weight"};
  std::set<std::string> want = {"embed_tokens.weight", "norm.weight"};
  for (const char* layer : {"layers.0.", "layers.1."}) {
    for (const auto& name : want_layer) want.insert(layer + name);
  }
  EXPECT_EQ(parameter_names(*qwen), want);
  DecoderModel gemma(tiny_decoder(DecoderFamily::kGemma, 1));
  EXPECT_EQ(gemma->named_parameters(true)["layers.0.self_attn.k_proj.weight"].sizes(),
            (std::vector<int64_t>{8, 32}));
  EXPECT_EQ(gemma->named_parameters(true).find("layers.0.self_attn.q_proj.bias"), nullptr);
  // Gemma scales embeddings by sqrt(hidden).
  const auto ids = torch::tensor({{3, 4}}, torch::kInt64);
  EXPECT_LT(max_abs_diff(gemma->embed(ids), gemma->embed_tokens(ids) * std::sqrt(32.0)), 1e-5);
}

}  // namespace
}  // namespace fluxvla::models
