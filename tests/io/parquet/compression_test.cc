#include "fluxvla/io/parquet/compression.h"

#include "fluxvla/core/error.h"
#include "fluxvla/core/rng.h"
#include "test_support.h"

namespace fluxvla::io::parquet {
namespace {

class CompressionTest : public testing::FluxvlaTest {};

// Compressible bytes: a repeating pattern with every 7th byte random (from `seed`).
std::string sample_bytes(size_t n, uint64_t seed) {
  Rng rng(seed);
  std::string s(n, '\0');
  for (size_t i = 0; i < n; ++i) s[i] = static_cast<char>(i % 7 == 0 ? rng.uniform_int(0, 255) : 'a' + i % 3);
  return s;
}

TEST_F(CompressionTest, EveryCodecRoundTrips) {
  FLUXVLA_TEST_SEED_SCOPE(seed, 1);
  const std::string data = sample_bytes(10000, seed);
  for (Codec c : {Codec::kUncompressed, Codec::kSnappy, Codec::kZstd, Codec::kGzip}) {
    std::string packed;
    compress(c, reinterpret_cast<const uint8_t*>(data.data()), data.size(), &packed);
    std::string out(data.size(), '\0');
    decompress(c, reinterpret_cast<const uint8_t*>(packed.data()), packed.size(),
               reinterpret_cast<uint8_t*>(out.data()), out.size(), "page");
    EXPECT_EQ(out, data) << to_string(c);
    if (c != Codec::kUncompressed) {
      EXPECT_LT(packed.size(), data.size()) << to_string(c);
    }
  }
}

TEST_F(CompressionTest, CorruptOrMisSizedInputIsAnError) {
  FLUXVLA_TEST_SEED_SCOPE(seed, 1);
  const std::string data = sample_bytes(4000, seed);
  for (Codec c : {Codec::kSnappy, Codec::kZstd, Codec::kGzip}) {
    std::string packed;
    compress(c, reinterpret_cast<const uint8_t*>(data.data()), data.size(), &packed);
    std::string out(data.size(), '\0');
    // Wrong expected size.
    EXPECT_THROW(decompress(c, reinterpret_cast<const uint8_t*>(packed.data()), packed.size(),
                            reinterpret_cast<uint8_t*>(out.data()), out.size() - 1, "page"),
                 FormatError)
        << to_string(c);
    // Truncated streams.
    for (size_t cut : {size_t{0}, size_t{1}, packed.size() / 2, packed.size() - 1}) {
      EXPECT_THROW(decompress(c, reinterpret_cast<const uint8_t*>(packed.data()), cut,
                              reinterpret_cast<uint8_t*>(out.data()), out.size(), "page"),
                   FormatError)
          << to_string(c) << " cut " << cut;
    }
  }
  std::string out(4, '\0');
  FLUXVLA_EXPECT_THROW_WITH(
      decompress(Codec::kLz4, nullptr, 0, reinterpret_cast<uint8_t*>(out.data()), 4, "col x page 0"),
      FormatError, "col x page 0", "LZ4", "not supported");
}

}  // namespace
}  // namespace fluxvla::io::parquet
