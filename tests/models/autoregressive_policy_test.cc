// AutoregressivePolicy (OpenVLA pattern): the "adding a model" acceptance recipe (construction,
// finite gradients on every trainable parameter, save -> load -> bit-identical predictions,
// predict shape and determinism, overfitting a tiny batch), plus the family's own contract: the
// torch-side binning equals ActionBinTokenizer, KV-cached greedy decoding equals recomputing the
// whole sequence, prompt padding changes nothing, padded steps and per-sample weights, RTC prefix
// forcing, both vocabulary layouts and the config errors.
#include <torch/torch.h>

#include <algorithm>
#include <string>
#include <utility>
#include <vector>

#include "fluxvla/core/config_io.h"
#include "fluxvla/core/error.h"
#include "fluxvla/data/tokenizers/action_bins.h"
#include "fluxvla/models/policies/autoregressive_policy.h"
#include "fluxvla/models/vla.h"
#include "fluxvla/models/weights.h"
#include "policy_fixtures.h"
#include "test_support.h"

namespace fluxvla::models {
namespace {

using testing_fixtures::tiny_env;

// Actions uniform in [-1.2, 1.2] so that some clip at the bin range [-1, 1].
Batch tiny_batch(int64_t b, uint64_t seed) { return testing_fixtures::tiny_batch(b, seed, {2, false, 1.2}); }

Batch slice(const Batch& batch, int64_t i) {
  Batch out;
  for (const auto& [k, v] : batch.tensors) out.tensors[k] = v.narrow(0, i, 1);
  out.size = 1;
  return out;
}

// The test model's options; `overrides` ("key: value" YAML fragments) replace or add keys.
std::string config(const std::vector<std::pair<std::string, std::string>>& overrides = {}) {
  std::vector<std::pair<std::string, std::string>> kv = {
      {"type", "AutoregressivePolicy"},
      {"width", "32"},
      {"depth", "1"},
      {"heads", "4"},
      {"intermediate_size", "64"},
      {"vision",
       "{type: SiglipVision, patch_size: 4, width: 32, heads: 2, "
       "intermediate_size: 64}"},
      {"bins", "{num_bins: 32}"}};
  for (const auto& [key, value] : overrides) {
    auto it = std::find_if(kv.begin(), kv.end(), [&](const auto& e) { return e.first == key; });
    if (it != kv.end()) {
      it->second = value;
    } else {
      kv.emplace_back(key, value);
    }
  }
  std::string out = "{";
  for (const auto& [key, value] : kv) out += (out.size() > 1 ? ", " : "") + key + ": " + value;
  return out + "}";
}

class AutoregressivePolicyTest : public testing::FluxvlaTest {
 protected:
  void SetUp() override {
    FluxvlaTest::SetUp();
    register_models(registry_);
  }
  std::shared_ptr<VLA> build(const std::string& yaml, uint64_t seed = 1, const ModelEnv& env = tiny_env()) {
    torch::manual_seed(seed);
    return registry_.build<VLA>(parse_yaml(yaml, "model.yaml"), "model", env);
  }
  Registry registry_;
  testing::TempDir dir_;
};

TEST_F(AutoregressivePolicyTest, ActionTokensAreExactlyTheActionBinTokenizers) {
  const uint64_t seed = trace_seed(7);
  for (auto convention : {data::ActionBinConvention::kOpenVla, data::ActionBinConvention::kUniform}) {
    data::ActionBinOptions o;
    o.num_bins = 256;
    o.convention = convention;
    const data::ActionBinTokenizer tok(o, 1000);
    torch::manual_seed(seed);
    // Random values beyond the clip range, the bounds themselves, every edge and its neighbours.
    std::vector<float> values;
    const torch::Tensor r = torch::rand({4000}) * 2.6 - 1.3;
    for (int64_t i = 0; i < r.numel(); ++i) values.push_back(r[i].item<float>());
    for (double e : tok.edges()) {
      const float f = static_cast<float>(e);
      values.insert(values.end(), {f, std::nextafter(f, -2.0f), std::nextafter(f, 2.0f)});
    }
    values.insert(values.end(), {-1.0f, 1.0f, -5.0f, 5.0f, 0.0f});
    const torch::Tensor actions = torch::tensor(values).view({-1, 1});
    const torch::Tensor ids = action_tokens_from_values(tok, actions);
    ASSERT_EQ(ids.sizes(), actions.sizes());
    const std::vector<int64_t> expected = tok.encode(values);
    for (size_t i = 0; i < values.size(); ++i) {
      ASSERT_EQ(ids[static_cast<int64_t>(i)][0].item<int64_t>(), expected[i]) << "x = " << values[i];
    }
    const torch::Tensor decoded = action_values_from_tokens(tok, ids);
    const std::vector<float> expected_values = tok.decode(expected);
    for (size_t i = 0; i < values.size(); ++i) {
      ASSERT_EQ(decoded[static_cast<int64_t>(i)][0].item<float>(), expected_values[i]);
    }
    EXPECT_EQ(ids.min().item<int64_t>(), tok.first_token_id());  // -5 -> the lowest bin's id ...
    EXPECT_EQ(ids.max().item<int64_t>(), 999);                   // ... the V - 1 convention
  }
  const data::ActionBinTokenizer tok({}, 300);
  FLUXVLA_EXPECT_THROW_WITH(action_tokens_from_values(tok, torch::tensor({0.5f, NAN})), InvalidArgument,
                            "NaN or inf");
  FLUXVLA_EXPECT_THROW_WITH(action_values_from_tokens(tok, torch::tensor({10}, torch::kLong)),
                            InvalidArgument, "[44, 299]");
}

TEST_F(AutoregressivePolicyTest, AcceptanceGradientsShapeDeterminismAndSaveLoad) {
  auto a = build(config(), 1);
  const Batch batch = tiny_batch(4, 3);
  const ForwardOutput out = a->forward(batch);
  ASSERT_EQ(out.loss.dim(), 0);
  std::vector<std::string> metric_names;
  for (const auto& [name, value] : out.metrics) {
    metric_names.push_back(name);
    EXPECT_TRUE(std::isfinite(value)) << name;
  }
  EXPECT_EQ(metric_names, (std::vector<std::string>{"ce", "token_accuracy", "l1"}));
  EXPECT_NEAR(out.metrics[0].second, out.loss.item<double>(), 1e-6);  // no weights: loss == ce
  out.loss.backward();
  int64_t checked = 0;
  for (const auto& p : a->named_parameters()) {
    ASSERT_TRUE(p.value().grad().defined()) << p.key();
    EXPECT_TRUE(torch::isfinite(p.value().grad()).all().item<bool>()) << p.key();
    EXPECT_GT(p.value().grad().abs().sum().item<double>(), 0.0) << p.key();
    ++checked;
  }
  EXPECT_GT(checked, 20);
  const torch::Tensor p1 = a->predict_action(batch, {});
  EXPECT_EQ(p1.sizes(), (std::vector<int64_t>{4, 5, 4}));
  EXPECT_EQ(p1.scalar_type(), torch::kFloat32);
  EXPECT_TRUE(torch::equal(p1, a->predict_action(batch, {})));
  PredictOptions other_seed;
  other_seed.noise_seed = 99;  // greedy: the seed changes nothing
  EXPECT_TRUE(torch::equal(p1, a->predict_action(batch, other_seed)));
  EXPECT_LE(p1.abs().max().item<double>(), 1.0);

  auto b = build(config(), 2);
  ASSERT_FALSE(torch::equal(p1, b->predict_action(batch, {})));
  save_safetensors(*a, dir_.path() / "ar.safetensors");
  const LoadReport report = load_weights(*b, dir_.path() / "ar.safetensors");
  EXPECT_TRUE(report.complete()) << report.summary();
  EXPECT_TRUE(torch::equal(p1, b->predict_action(batch, {})));
  EXPECT_EQ(a->wrap_units(), (std::vector<std::string>{"decoder.layers", "vision.tower.encoder.layers"}));
  EXPECT_EQ(a->freezable_modules(),
            (std::vector<std::string>{"vision", "projector", "state_proj", "decoder", "lm_head"}));
}

// Greedy decoding with a KV cache (prefill once, one token per step) equals recomputing the whole
// sequence every step: the masks and positions of the incremental path are those of training.
TEST_F(AutoregressivePolicyTest, KvCachedDecodingEqualsFullRecomputation) {
  using Overrides = std::vector<std::pair<std::string, std::string>>;
  for (Overrides extra : {Overrides{{"decoder_family", "llama"}},
                          Overrides{{"decoder_family", "gemma"},
                                    {"vision", "{type: ConvEncoder, channels: [8, 16], pooling: grid}"}},
                          Overrides{{"decoder_family", "qwen2"}, {"kv_heads", "2"}}}) {
    const std::string name = config(extra);
    auto cached = build(name, 4);
    extra.emplace_back("use_kv_cache", "false");
    auto full = build(config(extra), 4);
    // Sharpen the random attention so that a wrong mask or position flips greedy choices.
    for (VLA* m : {cached.get(), full.get()}) {
      torch::NoGradGuard no_grad;
      for (auto& p : m->named_parameters()) {
        if (p.key().rfind("decoder.layers.", 0) == 0 && p.key().find("_proj.weight") != std::string::npos) {
          p.value().mul_(6);
        }
      }
    }
    Batch batch = tiny_batch(3, 8);
    // Right padding in sample 0, left padding in sample 1, none in sample 2.
    batch.tensors["lang.mask"] =
        torch::tensor({{1, 1, 1, 1, 0, 0}, {0, 0, 0, 1, 1, 1}, {1, 1, 1, 1, 1, 1}}).to(torch::kBool);
    const torch::Tensor x = cached->predict_action(batch, {});
    EXPECT_TRUE(torch::equal(x, full->predict_action(batch, {}))) << name;
    // And each sample decodes as it would alone (no cross-talk through padding or batching).
    for (int64_t i = 0; i < 3; ++i) {
      EXPECT_TRUE(torch::allclose(cached->predict_action(slice(batch, i), {}), x.narrow(0, i, 1))) << name;
    }
  }
}

TEST_F(AutoregressivePolicyTest, PromptPaddingChangesNeitherLossNorPrediction) {
  auto model = build(config(), 3);
  torch::NoGradGuard no_grad;
  Batch batch = tiny_batch(2, 5);
  batch.tensors["lang.mask"] = torch::tensor({{1, 1, 1, 0, 0, 0}, {0, 0, 1, 1, 1, 1}}).to(torch::kBool);
  const double loss = model->forward(batch).loss.item<double>();
  const torch::Tensor pred = model->predict_action(batch, {});
  Batch changed = batch;
  torch::Tensor ids = batch.at("lang.tokens").clone();
  ids.index_put_({0, torch::indexing::Slice(3, 6)}, 7);
  ids.index_put_({1, torch::indexing::Slice(0, 2)}, 11);
  changed.tensors["lang.tokens"] = ids;
  EXPECT_NEAR(model->forward(changed).loss.item<double>(), loss, 1e-5);
  EXPECT_TRUE(torch::equal(model->predict_action(changed, {}), pred));
  // A left-padded prompt equals the same prompt right-padded (positions skip the padding).
  Batch left = batch, right = batch;
  left.tensors["lang.tokens"] = torch::tensor({{0, 0, 5, 6, 7, 8}}, torch::kLong).expand({2, 6});
  left.tensors["lang.mask"] = torch::tensor({{0, 0, 1, 1, 1, 1}}).to(torch::kBool).expand({2, 6});
  right.tensors["lang.tokens"] = torch::tensor({{5, 6, 7, 8, 0, 0}}, torch::kLong).expand({2, 6});
  right.tensors["lang.mask"] = torch::tensor({{1, 1, 1, 1, 0, 0}}).to(torch::kBool).expand({2, 6});
  EXPECT_NEAR(model->forward(left).loss.item<double>(), model->forward(right).loss.item<double>(), 1e-5);
  EXPECT_TRUE(torch::equal(model->predict_action(left, {}), model->predict_action(right, {})));
}

TEST_F(AutoregressivePolicyTest, PaddedStepsAndMaskedDimensionsGetNoLossAndWeightsScale) {
  auto model = build(config(), 5);
  torch::NoGradGuard no_grad;
  Batch batch = tiny_batch(2, 6);
  const double l0 = model->forward(slice(batch, 0)).loss.item<double>();
  const double l1 = model->forward(slice(batch, 1)).loss.item<double>();
  EXPECT_NEAR(model->forward(batch).loss.item<double>(), (l0 + l1) / 2, 1e-5);
  batch.tensors["weight"] = torch::tensor({2.0f, 0.0f});
  EXPECT_NEAR(model->forward(batch).loss.item<double>(), 2.0 * l0 / 2.0, 1e-5);
  batch.tensors["weight"] = torch::tensor({0.5f, 3.0f});
  const ForwardOutput weighted = model->forward(batch);
  EXPECT_NEAR(weighted.loss.item<double>(), (0.5 * l0 + 3.0 * l1) / 2.0, 1e-5);
  EXPECT_NEAR(weighted.metrics[0].second, (l0 + l1) / 2, 1e-5);  // ce: before weighting
  batch.tensors.erase("weight");

  // Padded steps (a middle one included) and masked dimensions: changing their targets changes
  // neither the loss nor any metric.
  batch.tensors["action_is_pad"] =
      torch::tensor({{false, false, true, true, true}, {false, true, false, false, false}});
  batch.tensors["action_dim_mask"] = torch::tensor({{true, true, true, false}, {true, true, true, true}});
  const ForwardOutput padded = model->forward(batch);
  Batch changed = batch;
  changed.tensors["action"] = batch.at("action").clone();
  changed.tensors["action"].index_put_({0, 3}, 0.9);
  changed.tensors["action"].index_put_({1, 1}, -0.9);
  changed.tensors["action"].index_put_({0, torch::indexing::Slice(), 3}, 0.7);
  const ForwardOutput after = model->forward(changed);
  EXPECT_NEAR(after.loss.item<double>(), padded.loss.item<double>(), 1e-6);
  for (size_t i = 0; i < after.metrics.size(); ++i) {
    EXPECT_NEAR(after.metrics[i].second, padded.metrics[i].second, 1e-6) << after.metrics[i].first;
  }
  // Changing a valid target does change it.
  changed.tensors["action"].index_put_({1, 4, 0}, -changed.at("action")[1][4][0]);
  EXPECT_NE(model->forward(changed).loss.item<double>(), padded.loss.item<double>());
}

TEST_F(AutoregressivePolicyTest, PrefixForcingReturnsThePrefixExactlyAndGuidanceIsRefused) {
  auto model = build(config(), 6);
  const Batch batch = tiny_batch(2, 9);
  PredictOptions o;
  o.rtc_mode = RtcMode::kPrefix;
  o.prefix_length = 2;
  o.prefix_actions = torch::rand({2, 5, 4}) * 2 - 1;
  const torch::Tensor out = model->predict_action(batch, o);
  EXPECT_TRUE(torch::equal(out.narrow(1, 0, 2), o.prefix_actions.narrow(1, 0, 2)));
  EXPECT_EQ(out.sizes(), (std::vector<int64_t>{2, 5, 4}));
  // The no-cache path forces the same tokens.
  auto full = build(config({{"use_kv_cache", "false"}}), 6);
  EXPECT_TRUE(torch::equal(full->predict_action(batch, o), out));
  o.prefix_actions = torch::rand({2, 1, 4});
  FLUXVLA_EXPECT_THROW_WITH(model->predict_action(batch, o), InvalidArgument, "prefix_actions [2, >= 2, 4]");
  o.rtc_mode = RtcMode::kGuidanceDirect;
  FLUXVLA_EXPECT_THROW_WITH(model->predict_action(batch, o), InvalidArgument, "guidance", "prefix");
}

TEST_F(AutoregressivePolicyTest, OverwriteLastUsesTheLastTextIdsAndAppendAddsNewOnes) {
  auto appended = build(config());
  auto overwrite = build(config({{"action_tokens", "overwrite_last"}}));
  auto vocab = [](VLA& m) { return m.named_parameters()["decoder.embed_tokens.weight"].size(0); };
  EXPECT_EQ(vocab(*appended), 50 + 32);
  EXPECT_EQ(vocab(*overwrite), 50);
  EXPECT_EQ(overwrite->named_parameters()["lm_head.weight"].size(0), 50);
  const Batch batch = tiny_batch(2, 4);
  const ForwardOutput out = overwrite->forward(batch);
  EXPECT_TRUE(std::isfinite(out.loss.item<double>()));
  EXPECT_EQ(overwrite->predict_action(batch, {}).sizes(), (std::vector<int64_t>{2, 5, 4}));
  ModelEnv no_prompt = tiny_env();
  no_prompt.max_prompt_length = 0;
  no_prompt.vocab_size = 0;
  auto state_and_image = build(config(), 1, no_prompt);
  EXPECT_EQ(vocab(*state_and_image), 32);
  Batch without = batch;
  without.tensors.erase("lang.tokens");
  without.tensors.erase("lang.mask");
  EXPECT_EQ(state_and_image->predict_action(without, {}).sizes(), (std::vector<int64_t>{2, 5, 4}));
}

TEST_F(AutoregressivePolicyTest, BadConfigsGiveClearConfigErrors) {
  FLUXVLA_EXPECT_THROW_WITH(build(config({{"widht", "32"}})), ConfigError, "widht", "did you mean 'width'");
  FLUXVLA_EXPECT_THROW_WITH(build(config({{"width", "30"}})), ConfigError, "width = 30", "heads = 4");
  FLUXVLA_EXPECT_THROW_WITH(build(config({{"kv_heads", "3"}})), ConfigError, "kv_heads = 3");
  FLUXVLA_EXPECT_THROW_WITH(build(config({{"decoder_family", "gpt2"}})), ConfigError,
                            "decoder_family = 'gpt2'");
  FLUXVLA_EXPECT_THROW_WITH(build(config({{"bins", "{num_bins: 1}"}})), ConfigError, "num_bins = 1");
  FLUXVLA_EXPECT_THROW_WITH(build(config({{"action_tokens", "overwrite_last"}, {"bins", "{num_bins: 64}"}})),
                            ConfigError, "overwrite_last", "vocabulary of 50 ids", "bins.num_bins");
  FLUXVLA_EXPECT_THROW_WITH(build(config({{"action_tokens", "overwrite"}})), ConfigError, "overwrite");
  FLUXVLA_EXPECT_THROW_WITH(build(config({{"vision", "{type: SiglipVision, patch_size: 5}"}})), ConfigError,
                            "patch_size 5", "16x16");
  FLUXVLA_EXPECT_THROW_WITH(build(config({{"freeze", "[decodr]"}})), ConfigError, "'decodr'",
                            "did you mean 'decoder'");
  auto frozen = build(config({{"freeze", "[vision, projector]"}}));
  for (const auto& p : frozen->named_parameters()) {
    const bool vision = p.key().rfind("vision.", 0) == 0 || p.key().rfind("projector.", 0) == 0;
    EXPECT_EQ(p.value().requires_grad(), !vision) << p.key();
  }
}

TEST_F(AutoregressivePolicyTest, OverfitsATinyBatchAndGreedyDecodingReproducesIt) {
  auto model =
      build(config({{"width", "64"}, {"heads", "4"}, {"depth", "2"}, {"intermediate_size", "128"}}), 1);
  const Batch batch = tiny_batch(8, 11);
  const auto [first, last, metrics] = testing_fixtures::overfit(*model, batch, 150, 3e-3, 1);
  EXPECT_LT(last, first / 10) << "first " << first << " last " << last;
  EXPECT_GT(metrics[1].second, 0.9);  // token_accuracy
  // Greedy decoding (no teacher forcing) reproduces the memorized tokens: compare bin centres.
  const data::ActionBinTokenizer tok(data::ActionBinOptions{32, -1.0, 1.0}, 50 + 32);
  const torch::Tensor target =
      action_values_from_tokens(tok, action_tokens_from_values(tok, batch.at("action")));
  const double decoded_accuracy =
      (model->predict_action(batch, {}) == target).to(torch::kFloat32).mean().item<double>();
  EXPECT_GE(decoded_accuracy, 0.9) << "loss " << last;
}

}  // namespace
}  // namespace fluxvla::models
