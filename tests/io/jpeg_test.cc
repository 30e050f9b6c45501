#include "fluxvla/io/jpeg.h"

#include <fmt/format.h>
#include <turbojpeg.h>  // only to write a progressive JPEG, which JpegEncoder does not

#include <cmath>
#include <optional>
#include <random>

#include "test_support.h"

namespace fluxvla::io {
namespace {

class JpegTest : public testing::FluxvlaTest {};

std::span<const uint8_t> as_bytes(const std::string& s) {
  return {reinterpret_cast<const uint8_t*>(s.data()), s.size()};
}

// A smooth test image: gradients plus a soft blob (JPEG's error on it is small and stable).
Array smooth_image(int height, int width) {
  Array img = Array::zeros(DType::kUInt8, {height, width, 3});
  auto px = img.mutable_span<uint8_t>();
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const double r = std::hypot(x - width / 2.0, y - height / 2.0) / width;
      px[(y * width + x) * 3 + 0] = static_cast<uint8_t>(255.0 * x / (width - 1));
      px[(y * width + x) * 3 + 1] = static_cast<uint8_t>(255.0 * y / (height - 1));
      px[(y * width + x) * 3 + 2] = static_cast<uint8_t>(128 + 100 * std::exp(-8 * r * r));
    }
  }
  return img;
}

double mean_abs_diff(const Array& a, const Array& b) {
  const auto pa = a.span<uint8_t>();
  const auto pb = b.span<uint8_t>();
  double sum = 0;
  for (size_t i = 0; i < pa.size(); ++i) sum += std::abs(int(pa[i]) - int(pb[i]));
  return sum / static_cast<double>(pa.size());
}

TEST_F(JpegTest, RoundTripsWithEachSubsampling) {
  const Array img = smooth_image(48, 64);
  JpegEncoder encoder;
  JpegDecoder decoder;
  for (const auto s : {ChromaSubsampling::k444, ChromaSubsampling::k422, ChromaSubsampling::k420}) {
    SCOPED_TRACE(std::string(chroma_subsampling_name(s)));
    const std::string bytes = encoder.encode(img, {.quality = 95, .subsampling = s});
    const JpegInfo info = decoder.read_info(as_bytes(bytes));
    EXPECT_EQ(info.width, 64);
    EXPECT_EQ(info.height, 48);
    EXPECT_EQ(info.subsampling, s);
    EXPECT_EQ(info.colorspace, "YCbCr");
    const Array back = decoder.decode(as_bytes(bytes));
    EXPECT_EQ(back.describe(), "uint8[48, 64, 3]");
    EXPECT_LT(mean_abs_diff(img, back), 2.0);
  }
}

TEST_F(JpegTest, QualityTradesSizeForError) {
  const Array img = smooth_image(64, 64);
  const std::string low = encode_jpeg(img, {.quality = 10});
  const std::string high = encode_jpeg(img, {.quality = 98});
  EXPECT_LT(low.size(), high.size());
  EXPECT_GT(mean_abs_diff(img, decode_jpeg(as_bytes(low))), mean_abs_diff(img, decode_jpeg(as_bytes(high))));
}

TEST_F(JpegTest, DecodeIntoReusesTheBuffer) {
  const Array img = smooth_image(16, 24);
  const std::string bytes = encode_jpeg(img);
  Array out = Array::zeros(DType::kUInt8, {16, 24, 3});
  JpegDecoder decoder;
  decoder.decode_into(as_bytes(bytes), &out);
  EXPECT_TRUE(out.equals(decoder.decode(as_bytes(bytes))));
  Array wrong = Array::zeros(DType::kUInt8, {16, 25, 3});
  FLUXVLA_EXPECT_THROW_WITH(decoder.decode_into(as_bytes(bytes), &wrong), InvalidArgument, "[16, 24, 3]");
}

TEST_F(JpegTest, BadArguments) {
  FLUXVLA_EXPECT_THROW_WITH(encode_jpeg(Array::zeros(DType::kFloat32, {4, 4, 3})), InvalidArgument,
                            "uint8 [H, W, 3]");
  FLUXVLA_EXPECT_THROW_WITH(encode_jpeg(Array::zeros(DType::kUInt8, {4, 4})), InvalidArgument, "[H, W, 3]");
  FLUXVLA_EXPECT_THROW_WITH(encode_jpeg(Array::zeros(DType::kUInt8, {4, 4, 3}), {.quality = 0}),
                            InvalidArgument, "quality = 0");
  FLUXVLA_EXPECT_THROW_WITH(
      encode_jpeg(Array::zeros(DType::kUInt8, {4, 4, 3}), {.subsampling = ChromaSubsampling::kGray}),
      InvalidArgument, "gray");
}

TEST_F(JpegTest, GarbageAndEmptyInputAreFormatErrors) {
  FLUXVLA_EXPECT_THROW_WITH(decode_jpeg({}, {}, "cam.jpg"), FormatError, "cam.jpg", "too short");
  const std::string garbage = "this is not a jpeg at all, just some text";
  FLUXVLA_EXPECT_THROW_WITH(decode_jpeg(as_bytes(garbage), {}, "cam.jpg"), FormatError, "cam.jpg");
}

TEST_F(JpegTest, EveryTruncationIsAnErrorWhenStrict) {
  const std::string good = encode_jpeg(smooth_image(32, 32), {.quality = 80});
  JpegDecoder decoder;
  for (size_t n = 0; n + 2 < good.size(); n += 3) {  // the last 2 bytes are the EOI marker
    EXPECT_THROW(decoder.decode(as_bytes(good.substr(0, n))), FormatError) << "length " << n;
  }
}

TEST_F(JpegTest, TruncatedDataDecodesWithAWarningWhenNotStrict) {
  expect_warnings();
  const std::string good = encode_jpeg(smooth_image(32, 32), {.quality = 80});
  const size_t sos = good.find("\xff\xda");  // start of scan: cut halfway through the entropy data
  ASSERT_NE(sos, std::string::npos);
  const std::string cut = good.substr(0, sos + (good.size() - sos) / 2);
  FLUXVLA_EXPECT_THROW_WITH(decode_jpeg(as_bytes(cut), {}, "cut.jpg"), FormatError, "cut.jpg", "warning");
  const Array partial = decode_jpeg(as_bytes(cut), {.strict = false}, "cut.jpg");
  EXPECT_EQ(partial.describe(), "uint8[32, 32, 3]");
}

TEST_F(JpegTest, MaxPixelsGuard) {
  const std::string good = encode_jpeg(smooth_image(32, 32));
  FLUXVLA_EXPECT_THROW_WITH(decode_jpeg(as_bytes(good), {.max_pixels = 100}), FormatError, "max_pixels");
}

// Decodes `bytes` with `decoder`; on FormatError returns nullopt after checking that the message
// names the input and the problem.
std::optional<Array> decode_or_named_error(JpegDecoder* decoder, const std::string& bytes, bool strict) {
  try {
    return decoder->decode(as_bytes(bytes), {.strict = strict}, "cam.jpg");
  } catch (const FormatError& e) {
    const std::string message = e.what();
    EXPECT_EQ(message.rfind("cam.jpg: ", 0), 0u) << message;
    EXPECT_NE(message.find("JPEG"), std::string::npos) << "the message does not say what failed: " << message;
    return std::nullopt;
  }
}

TEST_F(JpegTest, RandomCorruptionDecodesConsistentlyOrIsANamedFormatError) {
  // Each corrupted input is decoded strictly and leniently, by new decoders and by one decoder
  // shared by all trials (the serving path keeps one per connection). Per input and decoder: a
  // decode returns a uint8 [H, W, 3] image of the size its header declares, or throws a
  // FormatError naming the input; a strict decode never accepts what the lenient one refuses, and
  // when both accept they return the same pixels (strict only adds "stop on warning"). After any
  // refusal the shared decoder still decodes the valid image exactly. With new decoders all three
  // outcomes (both accept, lenient only, both refuse) must occur.
  expect_warnings();
  FLUXVLA_TEST_SEED_SCOPE(seed, 7);
  std::mt19937_64 rng(seed);
  const std::string good = encode_jpeg(smooth_image(32, 32), {.quality = 80});
  const Array reference = decode_jpeg(as_bytes(good));
  const int trials = testing::test_repeat(500);
  JpegDecoder shared;
  int both = 0, lenient_only = 0, neither = 0;
  for (int trial = 0; trial < trials; ++trial) {
    SCOPED_TRACE("trial " + std::to_string(trial));
    std::string bytes = good;
    const int flips = 1 + static_cast<int>(rng() % 8);
    for (int f = 0; f < flips; ++f) bytes[rng() % bytes.size()] = static_cast<char>(rng() & 0xff);
    for (const bool reuse : {false, true}) {
      SCOPED_TRACE(reuse ? "shared decoder" : "new decoders");
      JpegDecoder fresh_strict, fresh_lenient;
      const std::optional<Array> strict = decode_or_named_error(reuse ? &shared : &fresh_strict, bytes, true);
      const std::optional<Array> lenient =
          decode_or_named_error(reuse ? &shared : &fresh_lenient, bytes, false);
      for (const std::optional<Array>* out : {&strict, &lenient}) {
        if (!out->has_value()) continue;
        const JpegInfo info = read_jpeg_info(as_bytes(bytes));
        ASSERT_GT(info.width, 0);
        ASSERT_GT(info.height, 0);
        ASSERT_EQ((*out)->describe(), fmt::format("uint8[{}, {}, 3]", info.height, info.width));
      }
      if (strict) {
        ASSERT_TRUE(lenient.has_value()) << "the strict decoder accepted an input the lenient one refused";
        EXPECT_TRUE(strict->equals(*lenient)) << "strict and lenient decodes of one input differ";
      }
      if (reuse) {
        if (!strict || !lenient) {
          ASSERT_TRUE(shared.decode(as_bytes(good)).equals(reference))
              << "a refused input poisoned the decoder";
        }
      } else {
        ++(strict ? both : lenient ? lenient_only : neither);
      }
    }
  }
  EXPECT_GT(both, 0) << "no corrupted input decoded strictly";
  EXPECT_GT(lenient_only, 0) << "no corrupted input decoded with a warning only";
  EXPECT_GT(neither, 0) << "no corrupted input was refused";
}

// libturbojpeg 2.1 leaves a handle mid-header after a failed header read, and the next read of a
// valid JPEG then fails with the old error ("Bogus DQT index 15"); JpegDecoder replaces the handle
// after every failure. Each kind of failure is followed by valid decodes on the same decoder.
TEST_F(JpegTest, DecoderIsReusableAfterAnError) {
  expect_warnings();
  const std::string good = encode_jpeg(smooth_image(32, 32), {.quality = 80});
  const Array reference = decode_jpeg(as_bytes(good));
  std::string bad_dqt = good;
  const size_t dqt = good.find("\xff\xdb");  // the first quantization table
  ASSERT_NE(dqt, std::string::npos);
  bad_dqt[dqt + 4] = static_cast<char>(0x0f);  // table index 15: "Bogus DQT index"
  JpegDecoder decoder;
  FLUXVLA_EXPECT_THROW_WITH(decoder.decode(as_bytes(bad_dqt)), FormatError, "Bogus DQT index 15");
  EXPECT_EQ(decoder.decode(as_bytes(good)).describe(), "uint8[32, 32, 3]");

  const size_t sos = good.find("\xff\xda");
  ASSERT_NE(sos, std::string::npos);
  std::string no_image = good;
  no_image[4] = static_cast<char>(0xc9);  // APP0 length past the end
  const std::vector<std::pair<std::string, std::string>> failures = {
      {"bad DQT", bad_dqt},
      {"no image", no_image},
      {"header only", good.substr(0, sos)},
      {"half scan", good.substr(0, sos + (good.size() - sos) / 2)},
      {"garbage", "\xff\xd8\xff" + std::string(300, '\x55')},
  };
  Array out = Array::zeros(DType::kUInt8, {32, 32, 3});
  for (const auto& [name, bytes] : failures) {
    SCOPED_TRACE(name);
    for (const bool strict : {true, false}) {
      if (strict) {
        EXPECT_THROW((void)decoder.decode(as_bytes(bytes)), FormatError);
      } else {
        try {
          (void)decoder.decode(as_bytes(bytes), {.strict = false});  // "half scan" decodes
        } catch (const FormatError&) {
        }
      }
      EXPECT_EQ(decoder.read_info(as_bytes(good)).width, 32);
      EXPECT_TRUE(decoder.decode(as_bytes(good)).equals(reference));
      try {
        decoder.decode_into(as_bytes(bytes), &out, {.strict = strict});
      } catch (const FormatError&) {
      }
      decoder.decode_into(as_bytes(good), &out);
      EXPECT_TRUE(out.equals(reference));
    }
  }
}

// When a marker segment's length runs past the end of the data (here APP0's), libjpeg skips to the
// end, warns "Premature end of JPEG file", inserts a fake EOI and finds no image; libturbojpeg 2.1
// then reports success without a size from its header read, and a warning (not an error) from the
// decode. Found by RandomCorruptionDecodesConsistentlyOrIsANamedFormatError (seed 7, trial 198),
// where it decoded leniently to uint8[0, 0, 3].
TEST_F(JpegTest, DatastreamWithoutAnImageIsAFormatError) {
  expect_warnings();
  const std::string good = encode_jpeg(smooth_image(32, 32), {.quality = 80});
  std::string bad = good;
  ASSERT_EQ(bad.substr(0, 4), "\xff\xd8\xff\xe0");  // SOI, APP0 (JFIF)
  bad[4] = static_cast<char>(0xc9);                 // APP0 length 51472: past the end
  bad[5] = static_cast<char>(0x10);
  FLUXVLA_EXPECT_THROW_WITH(decode_jpeg(as_bytes(bad), {}, "cam.jpg"), FormatError, "cam.jpg",
                            "contains no image", "Premature end of JPEG file");
  FLUXVLA_EXPECT_THROW_WITH(decode_jpeg(as_bytes(bad), {.strict = false}, "cam.jpg"), FormatError, "cam.jpg",
                            "contains no image");
  FLUXVLA_EXPECT_THROW_WITH(read_jpeg_info(as_bytes(bad), "cam.jpg"), FormatError, "cam.jpg",
                            "contains no image");
  // A tables-only datastream (SOI, DQT, DHT, EOI: legal JPEG, used to prime abbreviated streams).
  const size_t sof = good.find("\xff\xc0");
  ASSERT_NE(sof, std::string::npos);
  std::string tables = good.substr(0, sof);
  for (size_t dht = good.find("\xff\xc4"); dht != std::string::npos; dht = good.find("\xff\xc4", dht + 2)) {
    const size_t length = (static_cast<uint8_t>(good[dht + 2]) << 8) | static_cast<uint8_t>(good[dht + 3]);
    tables += good.substr(dht, 2 + length);
  }
  tables += "\xff\xd9";
  FLUXVLA_EXPECT_THROW_WITH(decode_jpeg(as_bytes(tables), {.strict = false}, "cam.jpg"), FormatError,
                            "cam.jpg", "contains no image (only tables)");
}

// A 64x64 progressive JPEG (libjpeg's default 10-scan progression) written by libturbojpeg.
std::string progressive_jpeg() {
  const Array img = smooth_image(64, 64);
  const tjhandle handle = tjInitCompress();
  unsigned char* buffer = nullptr;
  unsigned long size = 0;
  const int rc = tjCompress2(handle, static_cast<const unsigned char*>(img.raw()), 64, 0, 64, TJPF_RGB,
                             &buffer, &size, TJSAMP_420, 80, TJFLAG_PROGRESSIVE);
  EXPECT_EQ(rc, 0) << tjGetErrorStr2(handle);
  std::string out = rc == 0 ? std::string(reinterpret_cast<const char*>(buffer), size) : std::string();
  tjFree(buffer);
  tjDestroy(handle);
  return out;
}

// libturbojpeg 2.1 reports a fatal error as a warning when a warning came first in the same file.
// A progressive file is read whole before any row is written, so the lenient decoder used to return
// an image that was never decoded: zeros from decode(), the previous frame from decode_into().
TEST_F(JpegTest, AnErrorAfterAWarningIsAnErrorWhenLenient) {
  expect_warnings();
  const std::string good = progressive_jpeg();
  std::vector<size_t> scans;  // SOS markers
  for (size_t p = good.find("\xff\xda"); p != std::string::npos; p = good.find("\xff\xda", p + 2))
    scans.push_back(p);
  ASSERT_GE(scans.size(), 4u);
  // Scan 1's entropy data starts after its SOS segment (marker + big-endian length).
  const size_t data0 = scans[0] + 2 + (static_cast<uint8_t>(good[scans[0] + 2]) << 8) +
                       static_cast<uint8_t>(good[scans[0] + 3]);
  std::string warned = good;  // scan 1: "Corrupt JPEG data: bad Huffman code", a warning
  for (size_t k = 5; k < 11; ++k) warned[data0 + k] = static_cast<char>(0xfe);
  std::string bad = warned;  // scan 4 then names component 0x77: "Invalid component ID 119 in SOS"
  bad[scans[3] + 5] = 0x77;
  FLUXVLA_EXPECT_THROW_WITH(decode_jpeg(as_bytes(bad), {}, "cam.jpg"), FormatError, "cam.jpg",
                            "warning treated as error", "bad Huffman code");
  FLUXVLA_EXPECT_THROW_WITH(decode_jpeg(as_bytes(bad), {.strict = false}, "cam.jpg"), FormatError, "cam.jpg",
                            "error after the warning", "Invalid component ID 119 in SOS");
  JpegDecoder decoder;
  Array out = decoder.decode(as_bytes(good));  // the previous frame
  FLUXVLA_EXPECT_THROW_WITH(decoder.decode_into(as_bytes(bad), &out, {.strict = false}, "cam.jpg"),
                            FormatError, "Invalid component ID 119 in SOS");
  // The warning alone still decodes leniently.
  FLUXVLA_EXPECT_THROW_WITH(decode_jpeg(as_bytes(warned), {}, "cam.jpg"), FormatError, "bad Huffman code");
  EXPECT_EQ(decode_jpeg(as_bytes(warned), {.strict = false}).describe(), "uint8[64, 64, 3]");
}

}  // namespace
}  // namespace fluxvla::io
