#include "fluxvla/io/npy.h"

#include <fmt/format.h>

#include <algorithm>
#include <random>

#include "test_support.h"

namespace fluxvla::io {
namespace {

namespace fs = std::filesystem;
using testing::TempDir;

class NpyTest : public testing::FluxvlaTest {};

std::span<const uint8_t> as_bytes(const std::string& s) {
  return {reinterpret_cast<const uint8_t*>(s.data()), s.size()};
}

std::string npy_v1(const std::string& dict, const std::string& data) {
  std::string header = dict;
  while ((10 + header.size() + 1) % 64 != 0) header.push_back(' ');
  header.push_back('\n');
  std::string out("\x93NUMPY\x01\x00", 8);
  out.push_back(static_cast<char>(header.size() & 0xff));
  out.push_back(static_cast<char>(header.size() >> 8));
  return out + header + data;
}

TEST_F(NpyTest, EncodesLikeNumpy) {
  // np.save of np.arange(6, dtype='<f4').reshape(2, 3) writes exactly this header.
  const Array a = Array::from_vector<float>({0, 1, 2, 3, 4, 5}, {2, 3});
  const std::string bytes = encode_npy(a);
  EXPECT_EQ(bytes.substr(0, 10), std::string("\x93NUMPY\x01\x00\x76\x00", 10));
  EXPECT_EQ(bytes.substr(10, 60).find("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }"), 0u);
  EXPECT_EQ(bytes.size(), 128u + 24u);
  EXPECT_EQ(bytes[127], '\n');
  EXPECT_NE(encode_npy(Array::zeros(DType::kInt64, {3})).find("'shape': (3,), }"), std::string::npos);
  EXPECT_NE(encode_npy(Array::scalar<double>(1.0)).find("'shape': (), }"), std::string::npos);
}

TEST_F(NpyTest, RoundTripsEveryNumpyDtype) {
  TempDir dir;
  const std::vector<Array> arrays = {
      Array::from_bools({true, false}, {2}),
      Array::from_vector<uint8_t>({1, 255}, {2, 1}),
      Array::from_vector<int8_t>({-1, 5}, {2}),
      Array::from_vector<int16_t>({-300}, {1}),
      Array::from_vector<int32_t>({1 << 30, -5}, {1, 2}),
      Array::from_vector<int64_t>({INT64_MIN}, {}),
      Array::from_vector<Float16>({Float16::from_float(1.5f)}, {1, 1, 1}),
      Array::from_vector<float>({1.25f, -0.5f, 3.0f}, {3}),
      Array::from_vector<double>({1e-300}, {1}),
      Array::zeros(DType::kFloat32, {0, 3}),
  };
  for (const Array& a : arrays) {
    SCOPED_TRACE(a.describe());
    EXPECT_TRUE(decode_npy(as_bytes(encode_npy(a))).equals(a));
    const fs::path p = dir.path() / "a.npy";
    write_npy(p, a);
    EXPECT_TRUE(read_npy(p).equals(a));
  }
}

TEST_F(NpyTest, ReadsVersion2And3AndBigEndian) {
  std::string v2 = encode_npy(Array::from_vector<int16_t>({1, 2}, {2}));
  // Rewrite as a 2.0 header: u32 length.
  const uint16_t len = static_cast<uint8_t>(v2[8]) | (static_cast<uint8_t>(v2[9]) << 8);
  std::string as_v2 = std::string("\x93NUMPY\x02\x00", 8) + std::string(1, static_cast<char>(len & 0xff)) +
                      std::string(1, static_cast<char>(len >> 8)) + std::string(2, '\0') + v2.substr(10);
  EXPECT_EQ(decode_npy(as_bytes(as_v2)).at<int16_t>({1}), 2);
  as_v2[6] = 3;
  EXPECT_EQ(decode_npy(as_bytes(as_v2)).at<int16_t>({0}), 1);
  const std::string be = npy_v1("{'descr': '>i4', 'fortran_order': False, 'shape': (2,), }",
                                std::string("\x00\x00\x01\x02\xff\xff\xff\xfe", 8));
  const Array a = decode_npy(as_bytes(be));
  EXPECT_EQ(a.at<int32_t>({0}), 0x0102);
  EXPECT_EQ(a.at<int32_t>({1}), -2);
}

TEST_F(NpyTest, BFloat16IsRefusedOnWriteWithAHint) {
  FLUXVLA_EXPECT_THROW_WITH(encode_npy(Array::zeros(DType::kBFloat16, {2})), InvalidArgument, "bfloat16",
                            "kFloat32");
}

TEST_F(NpyTest, BadHeadersAreFormatErrors) {
  struct Case {
    std::string bytes;
    std::string needle;
  };
  const std::vector<Case> cases = {
      {"hello", "not an npy file"},
      {std::string("\x93NUMPY\x04\x00\x00\x00", 10), "unsupported npy version 4.0"},
      {std::string("\x93NUMPY\x01\x00\xff\x00{}", 12), "runs past the end"},
      {npy_v1("{'descr': '|O', 'fortran_order': False, 'shape': (1,), }", std::string(8, '\0')), "pickled"},
      {npy_v1("{'descr': '<f4', 'fortran_order': True, 'shape': (2, 2), }", std::string(16, '\0')),
       "fortran_order"},
      {npy_v1("{'descr': [('a', '<f4')], 'fortran_order': False, 'shape': (1,), }", std::string(4, '\0')),
       "structured"},
      {npy_v1("{'descr': '<c8', 'fortran_order': False, 'shape': (1,), }", std::string(8, '\0')),
       "unsupported npy descr '<c8'"},
      {npy_v1("{'descr': '|V2', 'fortran_order': False, 'shape': (1,), }", std::string(2, '\0')),
       "unsupported npy descr '|V2'"},
      {npy_v1("{'descr': '<f4', 'fortran_order': False, 'shape': (-1,), }", ""), "non-negative"},
      {npy_v1("{'descr': '<f4', 'fortran_order': False, 'shape': (99999999999999999999,), }", ""),
       "overflows"},
      {npy_v1("{'descr': '<f4', 'fortran_order': False, 'shape': (4611686018427387904, 8), }", ""), "shape"},
      {npy_v1("{'descr': '<f4', 'fortran_order': False, 'shape': (3,), }", std::string(8, '\0')),
       "needs 12 data bytes but 8"},
      {npy_v1("{'descr': '<f4', 'fortran_order': False, 'shape': (1,), }", std::string(8, '\0')),
       "needs 4 data bytes but 8"},
      {npy_v1("{'descr': '<f4', 'shape': (1,), }", std::string(4, '\0')), "needs the keys"},
      {npy_v1("{'descr': '<f4', 'fortran_order': False, 'shape': (1,), 'x': 1}", std::string(4, '\0')),
       "unexpected key 'x'"},
      {npy_v1("{'descr': '|b1', 'fortran_order': False, 'shape': (2,), }", std::string("\x00\x07", 2)),
       "byte value 7"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.needle);
    FLUXVLA_EXPECT_THROW_WITH(decode_npy(as_bytes(c.bytes), "x.npy"), FormatError, "x.npy", c.needle);
  }
}

TEST_F(NpyTest, EveryTruncationIsAFormatError) {
  const std::string good = encode_npy(Array::from_vector<double>({1, 2, 3}, {3}));
  for (size_t n = 0; n < good.size(); ++n) {
    EXPECT_THROW(decode_npy(as_bytes(good.substr(0, n))), FormatError) << n;
  }
}

TEST_F(NpyTest, RandomHeaderCorruptionDecodesTheDataOrIsANamedFormatError) {
  // One byte of the 128-byte header is replaced per case; the data bytes [128, 152) are never
  // touched. A decode that succeeds must therefore return exactly them as int32 [2, 3] (only
  // padding or spelling changed), byte-swapped per element if the flip made the descr big-endian
  // ('<i4' -> '>i4'), or as float32 if it made it '<f4'. Anything else must be a FormatError that
  // names the input and says what is wrong. Both outcomes must occur.
  FLUXVLA_TEST_SEED_SCOPE(seed, 42);
  std::mt19937_64 rng(seed);
  const std::string good = encode_npy(Array::from_vector<int32_t>({1, 2, 3, 4, 5, 6}, {2, 3}));
  constexpr size_t kHeader = 128;
  ASSERT_EQ(good.size(), kHeader + 24);
  const std::string data = good.substr(kHeader);
  std::string swapped = data;
  for (size_t i = 0; i < swapped.size(); i += 4) std::reverse(swapped.begin() + i, swapped.begin() + i + 4);
  const size_t byte_order = good.find("'<i4'") + 1;  // the '<' of the descr; its kind letter follows
  ASSERT_NE(byte_order, std::string::npos + 1);
  int decoded = 0, refused = 0;
  auto check = [&](size_t at, uint8_t value) {
    std::string bytes = good;
    bytes[at] = static_cast<char>(value);
    SCOPED_TRACE(fmt::format("byte {} = 0x{:02x}", at, value));
    try {
      const Array a = decode_npy(as_bytes(bytes), "x.npy");
      ++decoded;
      const bool big_endian = at == byte_order && value == '>';
      const bool as_float = at == byte_order + 1 && value == 'f';
      EXPECT_EQ(a.describe(), as_float ? "float32[2, 3]" : "int32[2, 3]");
      ASSERT_EQ(a.nbytes(), data.size());
      EXPECT_EQ(std::string(static_cast<const char*>(a.raw()), a.nbytes()), big_endian ? swapped : data)
          << "the decoded values are not the file's data bytes" << (big_endian ? ", byte-swapped" : "");
    } catch (const FormatError& e) {
      ++refused;
      const std::string message = e.what();
      EXPECT_EQ(message.rfind("x.npy: ", 0), 0u) << message;
      EXPECT_GT(message.size(), std::string("x.npy: ").size() + 10) << "no reason given: " << message;
    }
  };
  // Every value of the descr's bytes ('<i4' and its quotes: the byte order and kind cases)...
  for (size_t at = byte_order - 1; at < byte_order + 4; ++at) {
    for (int value = 0; value < 256; ++value) check(at, static_cast<uint8_t>(value));
  }
  // ...and random bytes anywhere in the header.
  const int trials = testing::test_repeat(2000);
  for (int trial = 0; trial < trials; ++trial) {
    const size_t at = rng() % kHeader;
    check(at, static_cast<uint8_t>(rng() & 0xff));
  }
  EXPECT_GT(decoded, 0) << "no corrupted header decoded (padding flips should)";
  EXPECT_GT(refused, 0) << "no corrupted header was refused";
}

TEST_F(NpyTest, MissingFileIsAnIoError) {
  TempDir dir;
  FLUXVLA_EXPECT_THROW_WITH(read_npy(dir.path() / "none.npy"), IoError, "none.npy");
}

}  // namespace
}  // namespace fluxvla::io
