// Weight import / export: safetensors file and shards, libtorch archives (torch::save and
// pickles), name mapping, strict mode, shape / dtype errors, the report, export round trip.
#include <torch/torch.h>

#include <fstream>
#include <string>
#include <vector>

#include "fluxvla/io/safetensors.h"
#include "fluxvla/io/safetensors_checkpoint.h"
#include "fluxvla/models/decoder.h"
#include "fluxvla/models/tensor_convert.h"
#include "fluxvla/models/weights.h"
#include "test_support.h"

namespace fluxvla::models {
namespace {

class WeightsTest : public testing::FluxvlaTest {
 protected:
  void SetUp() override {
    FluxvlaTest::SetUp();
    torch::manual_seed(7);
  }
  testing::TempDir dir_;
};

DecoderModel tiny_model() {
  DecoderModelOptions o;
  o.vocab_size = 20;
  o.num_layers = 2;
  o.layer.hidden_size = 8;
  o.layer.intermediate_size = 12;
  o.layer.num_heads = 2;
  o.layer.num_kv_heads = 1;
  o.apply_family(DecoderFamily::kLlama);
  return DecoderModel(o);
}

void expect_same_tensors(const torch::nn::Module& a, const torch::nn::Module& b) {
  const auto sa = module_state_dict(a);
  const auto sb = module_state_dict(b);
  ASSERT_EQ(sa.size(), sb.size());
  for (size_t i = 0; i < sa.size(); ++i) {
    EXPECT_EQ(sa[i].first, sb[i].first);
    EXPECT_TRUE(sa[i].second.equal(sb[i].second)) << sa[i].first;
  }
}

// `state` with every name prefixed.
StateDict prefixed(const StateDict& state, const std::string& prefix) {
  StateDict out;
  for (const auto& [name, t] : state) out.emplace_back(prefix + name, t);
  return out;
}

TEST_F(WeightsTest, SafetensorsRoundTrip) {
  auto source = tiny_model();
  const auto path = dir_.path() / "model.safetensors";
  save_safetensors(*source, path, {{"format", "pt"}});
  EXPECT_EQ(io::SafetensorsFile::open(path).metadata().at("format"), "pt");
  auto target = tiny_model();
  const auto report = load_weights(*target, path);
  EXPECT_TRUE(report.complete());
  EXPECT_EQ(report.loaded.size(), module_state_dict(*target).size());
  expect_same_tensors(*source, *target);
  // The directory form finds model.safetensors.
  auto again = tiny_model();
  load_weights(*again, dir_.path());
  expect_same_tensors(*source, *again);
}

TEST_F(WeightsTest, ShardedDirectoryWithIndex) {
  auto source = tiny_model();
  io::NamedArrays arrays;
  for (const auto& [name, t] : module_state_dict(*source)) arrays.emplace_back(name, array_from_tensor(t));
  io::ShardedWriteOptions options;
  options.max_shard_bytes = 600;  // several shards
  const auto shard_dir = dir_.path() / "sharded";
  std::filesystem::create_directories(shard_dir);
  const auto index = io::write_safetensors_sharded(shard_dir, arrays, options);
  ASSERT_EQ(index.filename(), "model.safetensors.index.json");
  EXPECT_GT(io::SafetensorsCheckpoint::open(index).shards().size(), 2u);
  auto from_dir = tiny_model();
  EXPECT_TRUE(load_weights(*from_dir, shard_dir).complete());
  expect_same_tensors(*source, *from_dir);
  auto from_index = tiny_model();
  load_weights(*from_index, index);
  expect_same_tensors(*source, *from_index);
}

TEST_F(WeightsTest, PrefixRewritesPatternsAndIgnore) {
  auto source = tiny_model();
  // HF-style "model." prefix, one layer's attention renamed, plus a head we do not model.
  StateDict state;
  for (const auto& [name, t] : module_state_dict(*source)) {
    std::string n = "model." + name;
    if (name.rfind("layers.1.self_attn.", 0) == 0) n = "model.blocks.1.attn." + name.substr(19);
    state.emplace_back(n, t);
  }
  state.emplace_back("lm_head.weight", torch::zeros({20, 8}));
  state.emplace_back("extra.head.dense.weight", torch::zeros({2}));
  LoadOptions options;
  options.mapping.prefix_rewrites = {{"model.blocks.", "blocks."}, {"model.", ""}};
  options.mapping.patterns = {{"blocks.*.attn.**", "layers.*.self_attn.**"}};
  options.mapping.ignore = {"lm_head.*", "extra.**"};
  auto target = tiny_model();
  const auto report = load_state_dict(*target, state, options);
  EXPECT_TRUE(report.complete()) << report.summary();
  EXPECT_EQ(report.ignored, (std::vector<std::string>{"lm_head.weight", "extra.head.dense.weight"}));
  EXPECT_EQ(report.renamed.at("model.blocks.1.attn.q_proj.weight"), "layers.1.self_attn.q_proj.weight");
  expect_same_tensors(*source, *target);
}

TEST_F(WeightsTest, PatternMatching) {
  std::vector<std::string> caps;
  EXPECT_TRUE(match_name_pattern("layers.*.mlp.*", "layers.12.mlp.fc1", &caps));
  EXPECT_EQ(caps, (std::vector<std::string>{"12", "fc1"}));
  EXPECT_FALSE(match_name_pattern("layers.*.weight", "layers.1.mlp.weight"));  // * stops at '.'
  EXPECT_TRUE(match_name_pattern("layers.**.weight", "layers.1.mlp.weight", &caps));
  EXPECT_EQ(caps, (std::vector<std::string>{"1.mlp"}));
  EXPECT_FALSE(match_name_pattern("a.*", "a."));  // wildcards match one or more characters
  EXPECT_TRUE(match_name_pattern("exact.name", "exact.name"));
  NameMapping bad;
  bad.patterns = {{"a.*.b", "c.**.d"}};
  FLUXVLA_EXPECT_THROW_WITH(bad.validate(), InvalidArgument, "patterns[0]", "same wildcards");
}

TEST_F(WeightsTest, StrictModeNamesMissingAndUnexpected) {
  auto source = tiny_model();
  auto state = module_state_dict(*source);
  const std::string dropped = state[3].first;
  state.erase(state.begin() + 3);
  state.emplace_back("layers.9.mlp.up_proj.weight", torch::zeros({12, 8}));
  auto target = tiny_model();
  const auto before = module_state_dict(*target)[0].second.clone();
  FLUXVLA_EXPECT_THROW_WITH(load_state_dict(*target, state, {}, "ckpt.safetensors"), InvalidArgument,
                            "ckpt.safetensors", "strict load", "1 missing", dropped, "1 unexpected",
                            "layers.9.mlp.up_proj.weight");
  EXPECT_TRUE(module_state_dict(*target)[0].second.equal(before))
      << "a failed load must not modify the module";
  LoadOptions lenient;
  lenient.strict = false;
  const auto report = load_state_dict(*target, state, lenient);
  EXPECT_EQ(report.missing, (std::vector<std::string>{dropped}));
  EXPECT_EQ(report.unexpected, (std::vector<std::string>{"layers.9.mlp.up_proj.weight"}));
  EXPECT_NE(report.summary().find("missing 1"), std::string::npos) << report.summary();
  EXPECT_TRUE(module_state_dict(*target)[0].second.equal(module_state_dict(*source)[0].second));
}

TEST_F(WeightsTest, ShapeMismatchNamesTensorAndBothShapes) {
  auto target = tiny_model();
  auto state = module_state_dict(*tiny_model());
  for (auto& [name, t] : state) {
    if (name == "layers.0.mlp.up_proj.weight") t = torch::zeros({12, 6});
  }
  LoadOptions options;
  options.strict = false;  // shapes are checked in both modes
  FLUXVLA_EXPECT_THROW_WITH(load_state_dict(*target, prefixed(state, "model."),
                                            LoadOptions{{{{"model.", ""}}, {}, {}}, false, true}),
                            InvalidArgument, "'layers.0.mlp.up_proj.weight'",
                            "checkpoint 'model.layers.0.mlp.up_proj.weight'", "checkpoint shape [12, 6]",
                            "module shape [12, 8]");
  FLUXVLA_EXPECT_THROW_WITH(load_state_dict(*target, state, options), InvalidArgument, "[12, 6]", "[12, 8]");
}

TEST_F(WeightsTest, DtypeConversionIsReported) {
  auto source = tiny_model();
  StateDict bf16;
  for (const auto& [name, t] : module_state_dict(*source)) bf16.emplace_back(name, t.to(torch::kBFloat16));
  const auto path = dir_.path() / "bf16.safetensors";
  write_state_dict_safetensors(bf16, path);
  auto target = tiny_model();
  const auto report = load_weights(*target, path);
  EXPECT_EQ(report.converted.size(), bf16.size());
  const auto& w = module_state_dict(*target)[0].second;
  EXPECT_EQ(w.scalar_type(), torch::kFloat32);
  EXPECT_TRUE(w.equal(bf16[0].second.to(torch::kFloat32)));
  LoadOptions no_conversion;
  no_conversion.allow_dtype_conversion = false;
  FLUXVLA_EXPECT_THROW_WITH(load_weights(*target, path, no_conversion), InvalidArgument, "loading weights",
                            "BFloat16", "conversion disabled");
  StateDict ints = {{"norm.weight", torch::zeros({8}, torch::kInt64)}};
  LoadOptions lenient;
  lenient.strict = false;
  FLUXVLA_EXPECT_THROW_WITH(load_state_dict(*target, ints, lenient), InvalidArgument, "'norm.weight'",
                            "Long");
}

TEST_F(WeightsTest, TwoNamesOntoOneTensorIsAnError) {
  auto target = tiny_model();
  StateDict state = {{"model.norm.weight", torch::ones({8})}, {"norm.weight", torch::ones({8})}};
  LoadOptions options;
  options.strict = false;
  options.mapping.prefix_rewrites = {{"model.", ""}};
  FLUXVLA_EXPECT_THROW_WITH(load_state_dict(*target, state, options), InvalidArgument, "'model.norm.weight'",
                            "'norm.weight'", "both map");
}

TEST_F(WeightsTest, LibtorchArchiveOfAModule) {
  auto source = tiny_model();
  const auto path = dir_.path() / "model.pt";
  torch::save(source, path.string());
  const auto state = read_state_dict(path);
  std::vector<std::string> names;
  for (const auto& [name, t] : state) names.push_back(name);
  std::vector<std::string> want;
  for (const auto& [name, t] : module_state_dict(*source)) want.push_back(name);
  std::sort(names.begin(), names.end());
  std::sort(want.begin(), want.end());
  EXPECT_EQ(names, want);
  auto target = tiny_model();
  load_weights(*target, path);
  expect_same_tensors(*source, *target);
}

TEST_F(WeightsTest, PickledDictOfTensors) {
  c10::Dict<std::string, torch::Tensor> inner;
  inner.insert("weight", torch::arange(4, torch::kFloat32));
  inner.insert("bias", torch::ones({2}));
  c10::impl::GenericDict outer(c10::StringType::get(), c10::AnyType::get());
  outer.insert("fc", inner);
  outer.insert("scale", torch::tensor({2.0f}));
  outer.insert("epoch", 3);
  const auto bytes = torch::pickle_save(outer);
  const auto path = dir_.path() / "state.pth";
  std::ofstream(path, std::ios::binary).write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  const auto state = read_state_dict(path);
  ASSERT_EQ(state.size(), 3u);
  EXPECT_EQ(state[0].first, "fc.weight");
  EXPECT_TRUE(state[0].second.equal(torch::arange(4, torch::kFloat32)));
  EXPECT_EQ(state[1].first, "fc.bias");
  EXPECT_EQ(state[2].first, "scale");
}

TEST_F(WeightsTest, UnreadableFilesNameThePath) {
  const auto garbage = dir_.write("junk.bin", "not a checkpoint at all");
  FLUXVLA_EXPECT_THROW_WITH(read_state_dict(garbage), FormatError, "junk.bin", "neither a libtorch archive");
  FLUXVLA_EXPECT_THROW_WITH(read_state_dict(dir_.path() / "absent.safetensors"), IoError,
                            "absent.safetensors");
  auto model = tiny_model();
  const auto bad = dir_.write("bad.safetensors", "\x01\x00\x00\x00\x00\x00\x00\x00{");
  FLUXVLA_EXPECT_THROW_WITH(load_weights(*model, bad), FormatError, "loading weights", "bad.safetensors");
}

TEST_F(WeightsTest, ArrayTensorBoundary) {
  const auto array = Array::from_vector<float>({1, 2, 3, 4, 5, 6}, {2, 3});
  const auto tensor = tensor_from_array(array);
  EXPECT_EQ(tensor.data_ptr(), array.raw());  // zero-copy
  EXPECT_EQ(tensor.sizes(), (std::vector<int64_t>{2, 3}));
  const auto back = array_from_tensor(tensor.t());  // non-contiguous input is made contiguous
  EXPECT_EQ(back.shape(), (Shape{3, 2}));
  EXPECT_EQ(back.at<float>({0, 1}), 4.0f);
  EXPECT_EQ(from_torch_dtype(torch::kBFloat16), DType::kBFloat16);
  FLUXVLA_EXPECT_THROW_WITH(from_torch_dtype(torch::kComplexFloat), InvalidArgument, "ComplexFloat");
}

}  // namespace
}  // namespace fluxvla::models
