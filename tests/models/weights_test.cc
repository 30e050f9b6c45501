// Weight import / export: safetensors file and shards, libtorch archives (torch::save and
// pickles), Python torch.save files (hand-assembled pickles: OrderedDict, views, shared storages,
// refused globals / opcodes, truncation), pytorch_model.bin directories and shards, name mapping,
// strict mode, shape / dtype errors, the report, export round trip.
#include <caffe2/serialize/inline_container.h>
#include <torch/torch.h>

#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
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
    torch::manual_seed(trace_seed(7));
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
  const torch::Tensor w = module_state_dict(*target)[0].second;  // a copy: the dict is a temporary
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

// ---------------------------------------------------------------------------------------------
// Python torch.save files (torch_pickle.h), assembled by hand from the opcodes torch.save emits
// (CPython pickletools names) inside the zip layout torch.save writes (PyTorchStreamWriter).

std::string le32(uint32_t v) {
  std::string out(4, '\0');
  for (int k = 0; k < 4; ++k) out[k] = static_cast<char>((v >> (8 * k)) & 0xff);
  return out;
}

struct Pickle {
  std::string bytes = "\x80\x02";  // PROTO 2
  Pickle& raw(const std::string& s) {
    bytes += s;
    return *this;
  }
  Pickle& str(const std::string& s) {
    return raw("X" + le32(static_cast<uint32_t>(s.size())) + s);
  }  // BINUNICODE
  Pickle& integer(int64_t v) {
    if (v >= 0 && v < 256) return raw(std::string("K") + static_cast<char>(v));  // BININT1
    return raw("J" + le32(static_cast<uint32_t>(v)));                            // BININT
  }
  Pickle& global(const std::string& module, const std::string& name) {
    return raw("c" + module + "\n" + name + "\n");
  }
  Pickle& ints(const std::vector<int64_t>& v) {
    raw("(");
    for (const auto x : v) integer(x);
    return raw("t");
  }
  Pickle& ordered_dict() { return global("collections", "OrderedDict").raw(")R"); }
  // _rebuild_tensor_v2(('storage', torch.<type>, key, 'cpu', numel), offset, sizes, strides, False,
  // OrderedDict())
  Pickle& tensor(const std::string& type, const std::string& key, int64_t numel, int64_t offset,
                 const std::vector<int64_t>& sizes, const std::vector<int64_t>& strides) {
    global("torch._utils", "_rebuild_tensor_v2")
        .raw("((")
        .str("storage")
        .global("torch", type)
        .str(key)
        .str("cpu");
    integer(numel).raw("tQ").integer(offset).ints(sizes).ints(strides).raw("\x89");
    return ordered_dict().raw("tR");
  }
  std::string done() const { return bytes + "."; }  // STOP
};

// A torch.save-layout zip: <archive>/data.pkl, <archive>/data/<key>, <archive>/version.
std::filesystem::path write_torch_zip(const std::filesystem::path& path, const std::string& pickle,
                                      const std::map<std::string, std::string>& records = {}) {
  caffe2::serialize::PyTorchStreamWriter writer(path.string());
  writer.writeRecord("data.pkl", pickle.data(), pickle.size());
  for (const auto& [name, data] : records) writer.writeRecord(name, data.data(), data.size());
  writer.writeEndOfFile();
  return path;
}

template <class T>
std::string bytes_of(const std::vector<T>& v) {
  return std::string(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
}

std::vector<std::string> names_of(const StateDict& state) {
  std::vector<std::string> out;
  for (const auto& [name, t] : state) out.push_back(name);
  return out;
}

TEST_F(WeightsTest, TorchSaveOrderedDictWithMetadata) {
  // torch.save(model.state_dict()): OrderedDict() + SETITEMS, then BUILD {'_metadata': OrderedDict}.
  Pickle p;
  p.ordered_dict().raw("(");
  p.str("fc.weight").tensor("FloatStorage", "0", 6, 0, {2, 3}, {3, 1});
  p.str("fc.bias").tensor("FloatStorage", "1", 2, 0, {2}, {1});
  p.str("steps").tensor("LongStorage", "2", 1, 0, {}, {});
  p.str("mask").tensor("BoolStorage", "3", 2, 0, {2}, {1});
  p.raw("u}").str("_metadata").ordered_dict().str("").raw("}").str("version").integer(1).raw("sss").raw("b");
  const auto path = write_torch_zip(dir_.path() / "sd.pt", p.done(),
                                    {{"data/0", bytes_of<float>({0, 1, 2, 3, 4, 5})},
                                     {"data/1", bytes_of<float>({-1, 1})},
                                     {"data/2", bytes_of<int64_t>({int64_t{1} << 40})},
                                     {"data/3", bytes_of<uint8_t>({1, 0})}});
  const auto state = read_state_dict(path);
  EXPECT_EQ(names_of(state), (std::vector<std::string>{"fc.weight", "fc.bias", "steps", "mask"}));
  EXPECT_TRUE(state[0].second.equal(torch::arange(6, torch::kFloat32).reshape({2, 3})));
  EXPECT_TRUE(state[1].second.equal(torch::tensor({-1.0f, 1.0f})));
  EXPECT_EQ(state[2].second.dim(), 0);
  EXPECT_EQ(state[2].second.item<int64_t>(), int64_t{1} << 40);
  EXPECT_EQ(state[3].second.scalar_type(), torch::kBool);
  EXPECT_TRUE(state[3].second.equal(torch::tensor({true, false})));
}

TEST_F(WeightsTest, TorchSaveStridedViewsAndSharedStorage) {
  // One storage of 12 floats viewed three times: transposed [4, 3], row 1 (offset 4), and whole.
  Pickle p;
  p.raw("}(");
  p.str("t").tensor("FloatStorage", "0", 12, 0, {4, 3}, {1, 4});
  p.str("row").tensor("FloatStorage", "0", 12, 4, {4}, {1});
  p.str("all").tensor("FloatStorage", "0", 12, 0, {3, 4}, {4, 1});
  p.str("empty").tensor("FloatStorage", "1", 0, 0, {0, 5}, {5, 1});
  p.raw("u");
  std::vector<float> values(12);
  for (int k = 0; k < 12; ++k) values[k] = static_cast<float>(k);
  const auto path = write_torch_zip(dir_.path() / "views.pt", p.done(),
                                    {{"data/0", bytes_of(values)}, {"data/1", std::string()}});
  const auto state = read_state_dict(path);
  ASSERT_EQ(names_of(state), (std::vector<std::string>{"t", "row", "all", "empty"}));
  const auto base = torch::arange(12, torch::kFloat32).reshape({3, 4});
  EXPECT_TRUE(state[0].second.equal(base.t()));
  EXPECT_TRUE(state[0].second.is_contiguous());
  EXPECT_TRUE(state[1].second.equal(base[1]));
  EXPECT_TRUE(state[2].second.equal(base));
  EXPECT_EQ(state[3].second.sizes(), (std::vector<int64_t>{0, 5}));
  // Independent copies owning their memory.
  state[2].second.zero_();
  EXPECT_EQ(state[1].second[0].item<float>(), 4.0f);
}

TEST_F(WeightsTest, TorchSaveOneEntryAndNestedDictsSkipNonTensorLeaves) {
  // {'model': {'w': tensor}, 'epoch': 3, 'name': 'run', 'lr': 0.5, 'none': None, 'state': {0: tensor}}
  Pickle p;
  p.raw("}(").str("model").raw("}").str("w").tensor("HalfStorage", "0", 2, 0, {2}, {1}).raw("s");
  p.str("epoch").integer(3).str("name").str("run");
  p.str("lr").raw(std::string("G\x3f\xe0\x00\x00\x00\x00\x00\x00", 9)).str("none").raw("N");
  p.str("big").raw(std::string("\x8a\x09\x00\x00\x00\x00\x00\x00\x00\x00\x01", 11));  // LONG1 2**64
  p.str("state").raw("}").integer(0).raw("}").str("exp_avg");
  p.tensor("BFloat16Storage", "1", 1, 0, {1}, {1}).raw("ss");
  p.str("list").raw("](").tensor("DoubleStorage", "2", 1, 0, {}, {}).integer(7).raw("e").raw("u");
  const auto half = torch::tensor({1.5f, -2.0f}).to(torch::kFloat16);
  const auto bf16 = torch::tensor({3.0f}).to(torch::kBFloat16);
  const auto path = write_torch_zip(dir_.path() / "ckpt.pth", p.done(),
                                    {{"data/0", std::string(static_cast<const char*>(half.data_ptr()), 4)},
                                     {"data/1", std::string(static_cast<const char*>(bf16.data_ptr()), 2)},
                                     {"data/2", bytes_of<double>({0.25})}});
  const auto state = read_state_dict(path);
  EXPECT_EQ(names_of(state), (std::vector<std::string>{"model.w", "state.0.exp_avg", "list.0"}));
  EXPECT_TRUE(state[0].second.equal(half));
  EXPECT_TRUE(state[1].second.equal(bf16));
  EXPECT_EQ(state[2].second.item<double>(), 0.25);

  // A one-entry dict (SETITEM, which libtorch 1.13's pickle_load refuses).
  Pickle one;
  one.raw("}").str("only").tensor("IntStorage", "0", 2, 0, {2}, {1}).raw("s");
  const auto one_path =
      write_torch_zip(dir_.path() / "one.pt", one.done(), {{"data/0", bytes_of<int32_t>({7, -7})}});
  const auto one_state = read_state_dict(one_path);
  ASSERT_EQ(names_of(one_state), (std::vector<std::string>{"only"}));
  EXPECT_TRUE(one_state[0].second.equal(torch::tensor({7, -7}, torch::kInt32)));
}

TEST_F(WeightsTest, TorchSaveProtocol4FramesAndStackGlobal) {
  // pickle_protocol=4: FRAME, SHORT_BINUNICODE, MEMOIZE, STACK_GLOBAL, BINGET.
  const auto sbu = [](const std::string& s) { return std::string("\x8c") + static_cast<char>(s.size()) + s; };
  const std::string zero(1, '\0');
  // Memo (MEMOIZE numbers in order): 0 dict, 1 _rebuild_tensor_v2, 2 'storage', 3 ByteStorage, 4 OrderedDict.
  const std::string body =
      "}\x94(" + sbu("w") + sbu("torch._utils") + sbu("_rebuild_tensor_v2") + "\x93\x94((" + sbu("storage") +
      "\x94" + sbu("torch") + sbu("ByteStorage") + "\x93\x94" + sbu("0") + sbu("cpu") + "K\x03tQK" + zero +
      "K\x03\x85K\x01\x85\x89" + sbu("collections") + sbu("OrderedDict") + "\x93\x94)RtR" + sbu("v") +
      "h\x01((h\x02h\x03" + sbu("0") + sbu("cpu") + "K\x03tQK\x01K\x02\x85K\x01\x85\x89h\x04)RtRu.";
  std::string frame(8, '\0');
  for (int k = 0; k < 8; ++k) frame[k] = static_cast<char>((body.size() >> (8 * k)) & 0xff);
  const std::string pickle = std::string("\x80\x04\x95", 3) + frame + body;
  const auto path =
      write_torch_zip(dir_.path() / "p4.pt", pickle, {{"data/0", bytes_of<uint8_t>({9, 8, 7})}});
  const auto state = read_state_dict(path);
  ASSERT_EQ(names_of(state), (std::vector<std::string>{"w", "v"}));
  EXPECT_TRUE(state[0].second.equal(torch::tensor({9, 8, 7}, torch::kUInt8)));
  EXPECT_TRUE(state[1].second.equal(torch::tensor({8, 7}, torch::kUInt8)));
}

TEST_F(WeightsTest, TorchSaveRefusesCodeAndUnknownOpcodes) {
  // torch.save of an object whose __reduce__ is (os.system, ('echo',)): GLOBAL 'posix system',
  // never resolved, never called.
  const auto evil = write_torch_zip(dir_.path() / "evil.pt",
                                    Pickle{}.global("posix", "system").str("echo").raw("\x85R").done());
  FLUXVLA_EXPECT_THROW_WITH(read_state_dict(evil), FormatError, "evil.pt", "data.pkl",
                            "global 'posix.system'", "not allowed", "at byte 2");
  // The same through STACK_GLOBAL (protocol 4).
  const auto sbu = [](const std::string& s) { return std::string("\x8c") + static_cast<char>(s.size()) + s; };
  const auto evil4 = write_torch_zip(dir_.path() / "evil4.pt",
                                     std::string("\x80\x04", 2) + sbu("os") + sbu("system") + "\x93.");
  FLUXVLA_EXPECT_THROW_WITH(read_state_dict(evil4), FormatError, "evil4.pt", "global 'os.system'",
                            "at byte 14");
  // An allowed global that is not callable (a storage class) cannot be REDUCEd.
  const auto storage_call =
      write_torch_zip(dir_.path() / "call.pt", Pickle{}.global("torch", "FloatStorage").raw(")R").done());
  FLUXVLA_EXPECT_THROW_WITH(read_state_dict(storage_call), FormatError, "call.pt",
                            "'torch.FloatStorage' is not callable");
  // NEWOBJ (what a class instance pickles to) at byte 28.
  const auto newobj = write_torch_zip(dir_.path() / "obj.pt",
                                      Pickle{}.global("collections", "OrderedDict").raw(")\x81").done());
  FLUXVLA_EXPECT_THROW_WITH(read_state_dict(newobj), FormatError, "obj.pt", "opcode NEWOBJ (0x81)",
                            "at byte 28");
  // A list that contains itself (memo cycle) is refused, not recursed forever.
  const auto cycle =
      write_torch_zip(dir_.path() / "cycle.pt", Pickle{}.raw(std::string("]q\0h\0a", 6)).done());
  FLUXVLA_EXPECT_THROW_WITH(read_state_dict(cycle), FormatError, "cycle.pt", "nested deeper");
  // A bare tensor has no name.
  const auto bare =
      write_torch_zip(dir_.path() / "bare.pt", Pickle{}.tensor("FloatStorage", "0", 1, 0, {}, {}).done(),
                      {{"data/0", bytes_of<float>({1})}});
  FLUXVLA_EXPECT_THROW_WITH(read_state_dict(bare), FormatError, "bare.pt", "a single tensor");
  // Two tensors flattened onto one name.
  Pickle dup;
  dup.raw("}(").str("a.b").tensor("FloatStorage", "0", 1, 0, {}, {}).str("a").raw("}").str("b");
  dup.tensor("FloatStorage", "0", 1, 0, {}, {}).raw("su");
  const auto dup_path =
      write_torch_zip(dir_.path() / "dup.pt", dup.done(), {{"data/0", bytes_of<float>({1})}});
  FLUXVLA_EXPECT_THROW_WITH(read_state_dict(dup_path), FormatError, "dup.pt", "'a.b'");
}

TEST_F(WeightsTest, TorchSaveTruncatedAndInconsistentFiles) {
  Pickle p;
  p.raw("}").str("w").tensor("FloatStorage", "0", 4, 0, {4}, {1}).raw("s");
  const auto good =
      write_torch_zip(dir_.path() / "good.pt", p.done(), {{"data/0", bytes_of<float>({1, 2, 3, 4})}});
  EXPECT_EQ(read_state_dict(good).size(), 1u);
  // The zip cut in half (its central directory is at the end).
  std::ifstream in(good, std::ios::binary);
  const std::string whole((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const auto cut = dir_.write("cut.pt", whole.substr(0, whole.size() / 2));
  FLUXVLA_EXPECT_THROW_WITH(read_state_dict(cut), FormatError, "cut.pt", "cannot be read");
  // data.pkl without STOP; an argument running past the end.
  const auto no_stop = write_torch_zip(dir_.path() / "nostop.pt", p.bytes);
  FLUXVLA_EXPECT_THROW_WITH(read_state_dict(no_stop), FormatError, "nostop.pt", "data.pkl", "truncated",
                            "without STOP");
  const auto short_arg = write_torch_zip(dir_.path() / "short.pt", std::string("\x80\x02X\x64\x00\x00\x00"
                                                                               "abc",
                                                                               10));
  FLUXVLA_EXPECT_THROW_WITH(read_state_dict(short_arg), FormatError, "short.pt", "truncated", "100 bytes",
                            "at byte 2");
  // The storage record is missing; has the wrong size; the view runs past the storage.
  const auto missing = write_torch_zip(dir_.path() / "missing.pt", p.done());
  FLUXVLA_EXPECT_THROW_WITH(read_state_dict(missing), FormatError, "missing.pt", "'data/0'", "tensor 'w'",
                            "missing");
  const auto wrong =
      write_torch_zip(dir_.path() / "wrong.pt", p.done(), {{"data/0", bytes_of<float>({1, 2})}});
  FLUXVLA_EXPECT_THROW_WITH(read_state_dict(wrong), FormatError, "wrong.pt", "'data/0'", "has 8 bytes",
                            "expected 4 x Float");
  Pickle past;
  past.raw("}").str("w").tensor("FloatStorage", "0", 4, 2, {2, 2}, {2, 1}).raw("s");
  const auto over =
      write_torch_zip(dir_.path() / "over.pt", past.done(), {{"data/0", bytes_of<float>({1, 2, 3, 4})}});
  FLUXVLA_EXPECT_THROW_WITH(read_state_dict(over), FormatError, "over.pt", "reaches element 5",
                            "which has 4");
  // Big-endian files (a 'byteorder' record) and the legacy non-zip format are refused clearly.
  const auto big = write_torch_zip(dir_.path() / "big.pt", p.done(),
                                   {{"data/0", bytes_of<float>({1, 2, 3, 4})}, {"byteorder", "big"}});
  FLUXVLA_EXPECT_THROW_WITH(read_state_dict(big), FormatError, "big.pt", "byteorder 'big'");
  const auto little = write_torch_zip(dir_.path() / "little.pt", p.done(),
                                      {{"data/0", bytes_of<float>({1, 2, 3, 4})}, {"byteorder", "little"}});
  EXPECT_EQ(read_state_dict(little).size(), 1u);
  const auto legacy = dir_.write(
      "legacy.pt",
      std::string("\x80\x02\x8a\x0a\x6c\xfc\x9c\x46\xf9\x20\x6a\xa8\x50\x19.\x80\x02M\xe9\x03.", 21));
  FLUXVLA_EXPECT_THROW_WITH(read_state_dict(legacy), FormatError, "legacy.pt", "legacy torch.save format");
}

TEST_F(WeightsTest, PytorchModelBinDirectoryAndShards) {
  auto source = tiny_model();
  const auto state = module_state_dict(*source);
  // A torch.save-format zip of the module's tensors (torch::pickle_save writes that layout).
  const auto save_dict = [](const StateDict& tensors, const std::filesystem::path& path) {
    c10::impl::GenericDict dict(c10::StringType::get(), c10::TensorType::get());
    for (const auto& [name, t] : tensors) dict.insert(name, t);
    const auto bytes = torch::pickle_save(dict);
    std::ofstream(path, std::ios::binary).write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  };
  const auto single = dir_.path() / "single";
  std::filesystem::create_directories(single);
  save_dict(state, single / "pytorch_model.bin");
  auto target = tiny_model();
  EXPECT_TRUE(load_weights(*target, single).complete());
  expect_same_tensors(*source, *target);

  // pytorch_model.bin.index.json over two shards.
  const auto sharded = dir_.path() / "sharded";
  std::filesystem::create_directories(sharded);
  const size_t half = state.size() / 2;
  save_dict(StateDict(state.begin(), state.begin() + static_cast<std::ptrdiff_t>(half)),
            sharded / "pytorch_model-00001-of-00002.bin");
  save_dict(StateDict(state.begin() + static_cast<std::ptrdiff_t>(half), state.end()),
            sharded / "pytorch_model-00002-of-00002.bin");
  nlohmann::json index;
  for (size_t k = 0; k < state.size(); ++k) {
    index["weight_map"][state[k].first] =
        k < half ? "pytorch_model-00001-of-00002.bin" : "pytorch_model-00002-of-00002.bin";
  }
  dir_.write("sharded/pytorch_model.bin.index.json", index.dump());
  auto from_shards = tiny_model();
  EXPECT_TRUE(load_weights(*from_shards, sharded).complete());
  expect_same_tensors(*source, *from_shards);

  // A listed tensor missing from its shard; a shard path leaving the directory; an empty directory.
  index["weight_map"]["norm.weight"] = "pytorch_model-00001-of-00002.bin";
  const auto bad = dir_.write("bad/pytorch_model.bin.index.json", index.dump());
  std::filesystem::copy(sharded / "pytorch_model-00001-of-00002.bin", bad.parent_path());
  std::filesystem::copy(sharded / "pytorch_model-00002-of-00002.bin", bad.parent_path());
  FLUXVLA_EXPECT_THROW_WITH(read_state_dict(bad.parent_path()), FormatError, "pytorch_model.bin.index.json",
                            "'norm.weight'", "does not contain it");
  index["weight_map"]["norm.weight"] = "../single/pytorch_model.bin";
  const auto escape = dir_.write("escape/pytorch_model.bin.index.json", index.dump());
  FLUXVLA_EXPECT_THROW_WITH(read_state_dict(escape), FormatError, "leaves the checkpoint directory");
  std::filesystem::create_directories(dir_.path() / "nothing");
  FLUXVLA_EXPECT_THROW_WITH(read_state_dict(dir_.path() / "nothing"), IoError, "pytorch_model.bin");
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
