// The msgpack wire codec: arrays as {__ndarray__, npy} and {__jpeg__}, samples both ways, and
// named errors for malformed messages; the request client's timeout.
#include <gtest/gtest.h>

#include "fluxvla/core/error.h"
#include "fluxvla/serve/request_client.h"
#include "fluxvla/serve/wire_codec.h"
#include "test_support.h"

namespace fluxvla::serve {
namespace {

using json = nlohmann::json;

TEST(WireCodec, SamplesRoundTripThroughMsgpack) {
  Sample s;
  s.set("observation.state", Array::from_vector<float>({1.5f, -2, 3}, {3}));
  s.set("action", Array::from_vector<double>({1, 2, 3, 4, 5, 6}, {2, 3}));
  s.set("task", std::string("pick up the cube"));
  s.set("step", int64_t{7});
  s.set("reward", 0.25);
  s.set("done", true);
  const json message = {{"endpoint", "step"}, {"data", sample_to_wire(s)}};
  const std::string bytes = encode_message(message);
  const json back = decode_message(bytes, "test");
  EXPECT_EQ(back["endpoint"], "step");
  EXPECT_TRUE(back["data"]["action"]["__ndarray__"].get<bool>());
  EXPECT_TRUE(back["data"]["action"]["data"].is_binary());
  const Sample r = sample_from_wire(back["data"], "test");
  EXPECT_TRUE(r.array("observation.state").equals(s.array("observation.state")));
  EXPECT_TRUE(r.array("action").equals(s.array("action")));
  EXPECT_EQ(r.string("task"), "pick up the cube");
  EXPECT_EQ(r.integer("step"), 7);
  EXPECT_EQ(r.real("reward"), 0.25);
  EXPECT_TRUE(r.boolean("done"));
}

TEST(WireCodec, CameraFramesAsJpeg) {
  Array img = Array::zeros(DType::kUInt8, {16, 24, 3});
  for (int64_t y = 0; y < 16; ++y)
    for (int64_t x = 0; x < 24; ++x) img.mutable_at<uint8_t>({y, x, 0}) = static_cast<uint8_t>(10 * x);
  const json w = array_to_wire(img, {.jpeg_images = true, .jpeg_quality = 95});
  EXPECT_TRUE(w["__jpeg__"].get<bool>());
  const Array back = array_from_wire(decode_message(encode_message({{"x", w}}), "t")["x"], "t");
  ASSERT_EQ(back.shape(), img.shape());
  int worst = 0;
  for (int64_t i = 0; i < img.numel(); ++i)
    worst = std::max(worst, std::abs(int(back.span<uint8_t>()[i]) - int(img.span<uint8_t>()[i])));
  EXPECT_LE(worst, 12);  // lossy, but the same picture
  // Without the option, images are npy (exact).
  EXPECT_TRUE(array_to_wire(img)["__ndarray__"].get<bool>());
}

TEST(WireCodec, MalformedMessagesAreNamedErrors) {
  FLUXVLA_EXPECT_THROW_WITH(decode_message("\xc1", "server 'step' reply"), FormatError, "server 'step' reply",
                            "not a msgpack message (1 bytes)");
  const std::string truncated = encode_message({{"a", std::string(100, 'x')}}).substr(0, 20);
  FLUXVLA_EXPECT_THROW_WITH(decode_message(truncated, "r"), FormatError, "r: not a msgpack message");
  FLUXVLA_EXPECT_THROW_WITH(decode_message(encode_message(json::array({1, 2})), "r"), FormatError,
                            "expected a msgpack map, got array");
  const json bad_npy = {{"__ndarray__", true}, {"data", json::binary({1, 2, 3})}};
  FLUXVLA_EXPECT_THROW_WITH(sample_from_wire({{"observation.state", bad_npy}}, "reply"), FormatError,
                            "reply['observation.state']");
  FLUXVLA_EXPECT_THROW_WITH(array_from_wire({{"__ndarray__", true}, {"data", "text"}}, "k"), FormatError,
                            "k: 'data' must be msgpack bin");
  FLUXVLA_EXPECT_THROW_WITH(array_from_wire({{"shape", 3}}, "k"), FormatError,
                            "without __ndarray__ or __jpeg__");
  FLUXVLA_EXPECT_THROW_WITH(sample_from_wire({{"x", json::array({1})}}, "m"), FormatError, "m['x']",
                            "unsupported value of type array");
}

TEST(RequestClient, TimesOutNamingTheEndpoint) {
  testing::TempDir tmp;
  const std::string endpoint = "ipc://" + (tmp.path() / "nobody.sock").string();
  RequestClient c(endpoint, {.timeout_ms = 100, .retries = 2});
  FLUXVLA_EXPECT_THROW_WITH(c.request("ping"), IoError, endpoint, "no reply within 100 ms (2 tries)");
  EXPECT_EQ(c.reconnects(), 2);
  FLUXVLA_EXPECT_THROW_WITH(RequestClient("nonsense", {}), InvalidArgument, "cannot connect to 'nonsense'");
}

}  // namespace
}  // namespace fluxvla::serve
