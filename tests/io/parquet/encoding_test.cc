#include "fluxvla/io/parquet/encoding.h"

#include <cstring>

#include "fluxvla/core/error.h"
#include "fluxvla/core/rng.h"
#include "test_support.h"

namespace fluxvla::io::parquet {
namespace {

class EncodingTest : public testing::FluxvlaTest {};

TEST_F(EncodingTest, RleHybridRoundTripsRandomMixesOfRunsAndLiterals) {
  FLUXVLA_TEST_SEED_SCOPE(seed, 99);
  Rng rng(seed);
  const std::string context = "levels";
  const int trials = testing::test_repeat(300);
  for (int trial = 0; trial < trials; ++trial) {
    const int width = static_cast<int>(rng.uniform_int(1, 20));
    const size_t n = static_cast<size_t>(rng.uniform_int(0, 500));
    std::vector<uint32_t> values(n);
    for (size_t i = 0; i < n;) {
      const size_t run = static_cast<size_t>(rng.uniform_int(1, 30));
      const uint32_t v = static_cast<uint32_t>(rng.uniform_int(0, (int64_t{1} << width) - 1));
      const bool repeat = rng.bernoulli(0.5);
      for (size_t k = 0; k < run && i < n; ++k, ++i) {
        values[i] = repeat ? v : static_cast<uint32_t>(rng.uniform_int(0, (int64_t{1} << width) - 1));
      }
    }
    std::string encoded;
    rle_encode(values.data(), n, width, &encoded);
    std::vector<uint32_t> decoded(n);
    RleDecoder decoder(reinterpret_cast<const uint8_t*>(encoded.data()), encoded.size(), width, &context);
    decoder.decode(decoded.data(), n);
    ASSERT_EQ(decoded, values) << "trial " << trial << " width " << width;
  }
}

TEST_F(EncodingTest, RleRejectsTruncationAndOversizedValues) {
  const std::string context = "col 'a' page 3 definition levels";
  std::vector<uint32_t> values(100, 1);
  std::string encoded;
  rle_encode(values.data(), values.size(), 1, &encoded);
  std::vector<uint32_t> out(200);
  RleDecoder decoder(reinterpret_cast<const uint8_t*>(encoded.data()), encoded.size(), 1, &context);
  FLUXVLA_EXPECT_THROW_WITH(decoder.decode(out.data(), 200), FormatError, "page 3", "ended after 100 of 200");
  const uint8_t bad_run[] = {0x02, 0x05};  // RLE run of 1 value = 5 with bit width 2
  RleDecoder bad(bad_run, 2, 2, &context);
  FLUXVLA_EXPECT_THROW_WITH(bad.decode(out.data(), 1), FormatError, "does not fit 2 bits");
}

TEST_F(EncodingTest, PlainByteArrayBoundsAreChecked) {
  std::string data;
  const uint32_t len = 3;
  data.append(reinterpret_cast<const char*>(&len), 4);
  data.append("abc");
  const uint32_t lie = 1000;
  data.append(reinterpret_cast<const char*>(&lie), 4);
  data.append("xy");
  ByteArrays out;
  FLUXVLA_EXPECT_THROW_WITH(decode_plain_byte_array(reinterpret_cast<const uint8_t*>(data.data()),
                                                    data.size(), 2, &out, "col s page 0"),
                            FormatError, "col s page 0", "length 1000 exceeds");
  EXPECT_EQ(out.size(), 1u);
  EXPECT_EQ(out.at(0), "abc");
}

TEST_F(EncodingTest, DeltaBinaryPackedKnownEncoding) {
  // From the Parquet spec's example: values 1, 2, 3, 4, 5 -> block 128, 4 miniblocks, 5 values,
  // first 1, min delta 1, all bit widths 0.
  const uint8_t data[] = {0x80, 0x01, 0x04, 0x05, 0x02, 0x02, 0x00, 0x00, 0x00, 0x00};
  std::vector<uint8_t> out;
  const size_t used = decode_delta_binary_packed(data, sizeof(data), 5, 8, &out, "col");
  EXPECT_EQ(used, sizeof(data));
  int64_t values[5];
  std::memcpy(values, out.data(), sizeof(values));
  for (int i = 0; i < 5; ++i) EXPECT_EQ(values[i], i + 1);
  FLUXVLA_EXPECT_THROW_WITH(decode_delta_binary_packed(data, sizeof(data), 6, 8, &out, "col"), FormatError,
                            "holds 5 values, 6 needed");
  const uint8_t bad_block[] = {0x03, 0x04, 0x05, 0x02};
  FLUXVLA_EXPECT_THROW_WITH(decode_delta_binary_packed(bad_block, sizeof(bad_block), 5, 8, &out, "col"),
                            FormatError, "invalid block size");
}

TEST_F(EncodingTest, ByteStreamSplit) {
  // Two floats 1.0 (0x3f800000) and 2.0 (0x40000000), streams of byte k.
  const uint8_t data[] = {0x00, 0x00, 0x00, 0x00, 0x80, 0x00, 0x3f, 0x40};
  std::vector<uint8_t> out;
  decode_byte_stream_split(data, sizeof(data), 2, 4, &out, "col");
  float f[2];
  std::memcpy(f, out.data(), 8);
  EXPECT_EQ(f[0], 1.0f);
  EXPECT_EQ(f[1], 2.0f);
  EXPECT_THROW(decode_byte_stream_split(data, 7, 2, 4, &out, "col"), FormatError);
}

TEST_F(EncodingTest, BitWidth) {
  EXPECT_EQ(bit_width_for(0), 0);
  EXPECT_EQ(bit_width_for(1), 1);
  EXPECT_EQ(bit_width_for(255), 8);
  EXPECT_EQ(bit_width_for(256), 9);
}

}  // namespace
}  // namespace fluxvla::io::parquet
