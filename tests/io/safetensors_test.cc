#include "fluxvla/io/safetensors.h"

#include <fstream>
#include <random>

#include "test_support.h"

namespace fluxvla::io {
namespace {

namespace fs = std::filesystem;
using testing::TempDir;

class SafetensorsTest : public testing::FluxvlaTest {};

// A file made of an explicit header text and `data_size` data bytes (value 1).
fs::path make_file(const TempDir& dir, const std::string& header, size_t data_size,
                   const std::string& name = "t.st") {
  std::string bytes(8, '\0');
  for (int i = 0; i < 8; ++i)
    bytes[i] = static_cast<char>((static_cast<uint64_t>(header.size()) >> (8 * i)) & 0xff);
  bytes += header;
  bytes.append(data_size, '\1');
  return dir.write(name, bytes);
}

NamedArrays all_dtypes() {
  NamedArrays t;
  t.emplace_back("f64", Array::from_vector<double>({1.5, -2.25, 1e300}, {3}));
  t.emplace_back("f32", Array::from_vector<float>({1, 2, 3, 4, 5, 6}, {2, 3}));
  t.emplace_back("f16",
                 Array::from_vector<Float16>({Float16::from_float(0.5f), Float16::from_float(-3.0f)}, {2}));
  t.emplace_back("bf16", Array::from_vector<BFloat16>({BFloat16::from_float(7.0f)}, {1, 1}));
  t.emplace_back("i64", Array::from_vector<int64_t>({INT64_MIN, INT64_MAX}, {2}));
  t.emplace_back("i32", Array::from_vector<int32_t>({-7}, {}));
  t.emplace_back("i16", Array::from_vector<int16_t>({-300, 300, 1}, {3}));
  t.emplace_back("i8", Array::from_vector<int8_t>({-128, 127}, {2, 1}));
  t.emplace_back("u8", Array::from_vector<uint8_t>({0, 255, 9}, {3}));
  t.emplace_back("bool", Array::from_bools({true, false, true}, {3}));
  t.emplace_back("empty", Array::zeros(DType::kFloat32, {0, 4}));
  return t;
}

TEST_F(SafetensorsTest, RoundTripsEveryDtypeWithMetadataAsZeroCopyViews) {
  TempDir dir;
  const fs::path path = dir.path() / "model.safetensors";
  const NamedArrays tensors = all_dtypes();
  write_safetensors(path, tensors, {{"format", "pt"}, {"note", "ünïcode"}});
  std::map<std::string, Array> loaded;
  {
    const SafetensorsFile file = SafetensorsFile::open(path);
    EXPECT_EQ(file.metadata().at("format"), "pt");
    EXPECT_EQ(file.metadata().at("note"), "ünïcode");
    EXPECT_EQ(file.data_offset() % 8, 0u);
    ASSERT_EQ(file.tensors().size(), tensors.size());
    for (const auto& t : file.tensors()) EXPECT_TRUE(t.aligned) << t.name;
    // Layout: larger elements first (the reference writer's order).
    EXPECT_EQ(
        file.tensors().front().dtype == DType::kInt64 || file.tensors().front().dtype == DType::kFloat64,
        true);
    loaded = file.load_all();
  }  // file object gone: the views keep the mapping alive
  for (const auto& [name, expected] : tensors) {
    const Array& got = loaded.at(name);
    EXPECT_TRUE(got.equals(expected)) << name << ": " << got.describe() << " vs " << expected.describe();
    if (got.numel() > 0) {
      EXPECT_TRUE(got.is_readonly()) << name;
    }
  }
}

TEST_F(SafetensorsTest, ReadsAHandWrittenReferenceLayout) {
  // What the reference writer produces for {"a": float32 [2] = [1, 2]}.
  TempDir dir;
  const std::string header = R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}})";
  std::string bytes(8, '\0');
  bytes[0] = static_cast<char>(header.size());
  bytes += header;
  const float values[2] = {1.0f, 2.0f};
  bytes.append(reinterpret_cast<const char*>(values), 8);
  const SafetensorsFile file = SafetensorsFile::open(dir.write("a.safetensors", bytes));
  const Array a = file.tensor("a");
  EXPECT_EQ(a.describe(), "float32[2]");
  EXPECT_EQ(a.at<float>({1}), 2.0f);
  EXPECT_TRUE(file.metadata().empty());
  // 8 + 55 is not a multiple of 4: the view would be unaligned, so it is a copy.
  EXPECT_FALSE(file.info("a").aligned);
  EXPECT_FALSE(a.is_readonly());
}

TEST_F(SafetensorsTest, SerializeMatchesWrite) {
  TempDir dir;
  const NamedArrays tensors = all_dtypes();
  write_safetensors(dir.path() / "w.st", tensors, {{"k", "v"}});
  std::ifstream in(dir.path() / "w.st", std::ios::binary);
  const std::string written((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_EQ(serialize_safetensors(tensors, {{"k", "v"}}), written);
}

TEST_F(SafetensorsTest, MissingTensorAndBadNames) {
  TempDir dir;
  write_safetensors(dir.path() / "m.st", {{"x", Array::zeros(DType::kFloat32, {1})}});
  const SafetensorsFile file = SafetensorsFile::open(dir.path() / "m.st");
  FLUXVLA_EXPECT_THROW_WITH(file.tensor("y"), InvalidArgument, "m.st", "'y'");
  NamedArrays dup = {{"a", Array::zeros(DType::kFloat32, {1})}, {"a", Array::zeros(DType::kFloat32, {1})}};
  FLUXVLA_EXPECT_THROW_WITH(write_safetensors(dir.path() / "d.st", dup), InvalidArgument, "duplicate", "'a'");
  FLUXVLA_EXPECT_THROW_WITH(write_safetensors(dir.path() / "d.st", {{"__metadata__", Array()}}),
                            InvalidArgument, "__metadata__");
  EXPECT_FALSE(fs::exists(dir.path() / "d.st"));
}

struct BadHeaderCase {
  std::string header;
  size_t data_size;
  std::vector<std::string> needles;
};

TEST_F(SafetensorsTest, HeaderValidationNamesFileAndTensor) {
  const std::vector<BadHeaderCase> cases = {
      {"[1]", 0, {"does not start with"}},
      {"{\"a\":", 0, {"not valid JSON"}},
      {R"({"w":{"shape":[1],"data_offsets":[0,4]}})", 4, {"'w'", "dtype"}},
      {R"({"w":{"dtype":"F8_E4M3","shape":[1],"data_offsets":[0,1]}})",
       1,
       {"'w'", "unsupported dtype 'F8_E4M3'"}},
      {R"({"w":{"dtype":"F32","shape":[-1],"data_offsets":[0,4]}})", 4, {"'w'", "non-negative"}},
      {R"({"w":{"dtype":"F32","shape":[1.5],"data_offsets":[0,4]}})", 4, {"'w'", "non-negative"}},
      {R"({"w":{"dtype":"F32","shape":[1],"data_offsets":[0]}})", 4, {"'w'", "data_offsets"}},
      {R"({"w":{"dtype":"F32","shape":[1],"data_offsets":[4,0]}})", 4, {"'w'", "begin > end"}},
      {R"({"w":{"dtype":"F32","shape":[2],"data_offsets":[0,4]}})", 4, {"'w'", "needs 8 bytes", "hold 4"}},
      {R"({"w":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}})", 4, {"'w'", "past the data section"}},
      {R"({"w":{"dtype":"F32","shape":[4611686018427387904,4],"data_offsets":[0,8]}})",
       8,
       {"'w'", "overflows"}},
      {R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},"b":{"dtype":"F32","shape":[1],"data_offsets":[4,8]}})",
       8,
       {"'b'", "overlap", "'a'"}},
      {R"({"a":{"dtype":"F32","shape":[1],"data_offsets":[4,8]}})", 8, {"'a'", "hole"}},
      {R"({"a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]}})", 8, {"cover 4 bytes", "has 8"}},
      {R"({"__metadata__":{"k":1},"a":{"dtype":"U8","shape":[1],"data_offsets":[0,1]}})",
       1,
       {"__metadata__", "'k'"}},
      {R"({"__metadata__":[],"a":{"dtype":"U8","shape":[1],"data_offsets":[0,1]}})", 1, {"__metadata__"}},
      {R"({"a":{"dtype":"U8","shape":[1],"data_offsets":[0,1]},"a":{"dtype":"U8","shape":[1],"data_offsets":[0,1]}})",
       1,
       {"'a' twice"}},
      {"{\"a\xff\":{}}", 0, {"not valid JSON"}},
  };
  TempDir dir;
  for (size_t i = 0; i < cases.size(); ++i) {
    SCOPED_TRACE(cases[i].header);
    const fs::path p =
        make_file(dir, cases[i].header, cases[i].data_size, "case" + std::to_string(i) + ".st");
    try {
      SafetensorsFile::open(p);
      ADD_FAILURE() << "accepted";
    } catch (const FormatError& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find(p.filename().string()), std::string::npos) << msg;
      for (const auto& needle : cases[i].needles) EXPECT_NE(msg.find(needle), std::string::npos) << msg;
    }
  }
}

TEST_F(SafetensorsTest, LengthPrefixBounds) {
  TempDir dir;
  FLUXVLA_EXPECT_THROW_WITH(SafetensorsFile::open(dir.write("short.st", "abc")), FormatError, "short.st",
                            "too short");
  FLUXVLA_EXPECT_THROW_WITH(SafetensorsFile::open(dir.write("zero.st", std::string(8, '\0'))), FormatError,
                            "header length is 0");
  std::string huge(8, '\0');
  huge[7] = 0x7f;
  FLUXVLA_EXPECT_THROW_WITH(SafetensorsFile::open(dir.write("huge.st", huge + "{}")), FormatError,
                            "exceeds the limit");
  std::string past(8, '\0');
  past[0] = 100;
  FLUXVLA_EXPECT_THROW_WITH(SafetensorsFile::open(dir.write("past.st", past + "{}")), FormatError,
                            "past the end of the file");
  FLUXVLA_EXPECT_THROW_WITH(SafetensorsFile::open(make_file(dir, " {}", 0, "space.st")), FormatError,
                            "does not start with");
}

TEST_F(SafetensorsTest, BoolBytesOtherThanZeroOrOneAreRejected) {
  TempDir dir;
  const fs::path p = make_file(dir, R"({"m":{"dtype":"BOOL","shape":[2],"data_offsets":[0,2]}})", 0);
  std::string bytes;
  {
    std::ifstream in(p, std::ios::binary);
    bytes.assign((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  }
  bytes += std::string("\x01\x02", 2);
  const SafetensorsFile file = SafetensorsFile::open(dir.write("b.st", bytes));
  FLUXVLA_EXPECT_THROW_WITH(file.tensor("m"), FormatError, "'m'", "byte 1 is 2");
}

TEST_F(SafetensorsTest, EveryTruncationIsAFormatError) {
  const std::string bytes = serialize_safetensors(all_dtypes(), {{"format", "pt"}});
  TempDir dir;
  for (size_t n = 0; n < bytes.size(); ++n) {
    const fs::path p = dir.write("trunc.st", bytes.substr(0, n));
    EXPECT_THROW(SafetensorsFile::open(p), FormatError) << "length " << n;
  }
}

// Every corrupted file either opens (flips inside the data section are legal: any bytes are a
// valid tensor) and yields tensors of the declared size, or fails with a FormatError naming the
// file; both outcomes must occur.
TEST_F(SafetensorsTest, RandomCorruptionIsReadOrANamedError) {
  const std::string good = serialize_safetensors(all_dtypes(), {{"format", "pt"}});
  FLUXVLA_TEST_SEED_SCOPE(seed, 1234);
  std::mt19937_64 rng(seed);
  TempDir dir;
  int accepted = 0, rejected = 0;
  for (int iter = 0; iter < testing::test_repeat(300); ++iter) {
    std::string bytes = good;
    const int flips = 1 + static_cast<int>(rng() % 4);
    for (int f = 0; f < flips; ++f) bytes[rng() % bytes.size()] = static_cast<char>(rng() & 0xff);
    const fs::path p = dir.write("c.st", bytes);
    try {
      const SafetensorsFile file = SafetensorsFile::open(p);
      for (const auto& t : file.tensors()) {
        try {
          const Array a = file.tensor(t.name);
          ASSERT_EQ(a.nbytes(), t.nbytes()) << "iteration " << iter << " tensor " << t.name;
        } catch (const FormatError& e) {
          EXPECT_NE(std::string(e.what()).find(t.name), std::string::npos)
              << "iteration " << iter << ": " << e.what();
        }
      }
      ++accepted;
    } catch (const FormatError& e) {
      ++rejected;
      EXPECT_NE(std::string(e.what()).find("c.st"), std::string::npos)
          << "iteration " << iter << ": " << e.what();
    }
  }
  EXPECT_GT(accepted, 0);
  EXPECT_GT(rejected, 0);
}

}  // namespace
}  // namespace fluxvla::io
