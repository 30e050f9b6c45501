// The msgpack wire codec: arrays as {__ndarray__, npy} and {__jpeg__}, samples both ways, and
// named errors for malformed messages; the request client's timeout.
#include <gtest/gtest.h>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/io/npy.h"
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

// Our msgpack reader (bulk copies) against nlohmann's on every type and width the format has.
TEST(WireCodec, MsgpackReaderMatchesNlohmann) {
  json m = json::object();
  m["fixint"] = 7;
  m["neg_fixint"] = -5;
  m["u8"] = 200, m["u16"] = 60000, m["u32"] = 4000000000u, m["u64"] = uint64_t{1} << 60;
  m["i8"] = -100, m["i16"] = -30000, m["i32"] = -2000000000, m["i64"] = -(int64_t{1} << 60);
  m["f64"] = 0.1, m["t"] = true, m["f"] = false, m["nil"] = nullptr;
  m["fixstr"] = "abc", m["str8"] = std::string(200, 's'), m["str16"] = std::string(70000, 'l');
  m["bin8"] = json::binary(std::vector<uint8_t>(10, 1));
  m["bin16"] = json::binary(std::vector<uint8_t>(300, 2));
  m["bin32"] = json::binary(std::vector<uint8_t>(70000, 3));
  m["fixarray"] = json::array({1, "x", 2.5});
  json big = json::array();
  for (int i = 0; i < 70000; ++i) big.push_back(i);
  m["array32"] = big;
  json nested = json::object();
  for (int i = 0; i < 20; ++i) nested[fmt::format("key{}", i)] = {{"inner", i}};
  m["map16"] = nested;
  const std::string bytes = encode_message(m);
  const json ours = decode_message(bytes, "m");
  EXPECT_EQ(ours, json::from_msgpack(bytes.begin(), bytes.end()));
  EXPECT_EQ(ours, m);
  EXPECT_TRUE(ours["u64"].is_number_unsigned());
  EXPECT_TRUE(ours["i8"].is_number_integer());
  // float32 (Python's msgpack with use_single_float): 0xca
  const std::string f32(
      "\x81\xa1"
      "f\xca\x3f\xc0\x00\x00",
      8);
  EXPECT_EQ(decode_message(f32, "m")["f"].get<double>(), 1.5);
}

TEST(WireCodec, MalformedMessagesAreNamedErrors) {
  FLUXVLA_EXPECT_THROW_WITH(decode_message("\xc1", "server 'step' reply"), FormatError, "server 'step' reply",
                            "malformed msgpack at byte 0 of 1", "type byte 0xc1");
  const std::string truncated = encode_message({{"a", std::string(100, 'x')}}).substr(0, 20);
  FLUXVLA_EXPECT_THROW_WITH(decode_message(truncated, "r"), FormatError, "r: malformed msgpack",
                            "more bytes");
  FLUXVLA_EXPECT_THROW_WITH(decode_message(encode_message({{"a", 1}}) + "x", "r"), FormatError,
                            "1 trailing bytes");
  // A bin32 claiming 4 GiB in a 10-byte message: refused before any allocation.
  FLUXVLA_EXPECT_THROW_WITH(decode_message(std::string("\x81\xa1"
                                                       "a\xc6\xff\xff\xff\xff",
                                                       8),
                                           "r"),
                            FormatError, "needs 4294967295 more bytes");
  FLUXVLA_EXPECT_THROW_WITH(decode_message(std::string(200, '\x91'), "r"), FormatError,
                            "nested deeper than 64");
  FLUXVLA_EXPECT_THROW_WITH(decode_message(std::string("\x81\x01\x02", 3), "r"), FormatError,
                            "map key 0 is not a string");
  // A map claiming more entries than follow (found by tests/fuzz/serve_request_fuzz.cc).
  FLUXVLA_EXPECT_THROW_WITH(decode_message(std::string("\x83\xa7"
                                                       "13runti1",
                                                       10),
                                           "r"),
                            FormatError, "more bytes");
  FLUXVLA_EXPECT_THROW_WITH(decode_message(encode_message(json::array({1, 2})), "r"), FormatError,
                            "expected a msgpack map, got array");
  const json bad_npy = {{"__ndarray__", true}, {"data", json::binary({1, 2, 3})}};
  FLUXVLA_EXPECT_THROW_WITH(sample_from_wire({{"observation.state", bad_npy}}, "reply"), FormatError,
                            "reply['observation.state']");
  FLUXVLA_EXPECT_THROW_WITH(array_from_wire({{"__ndarray__", true}, {"data", 5}}, "k"), FormatError,
                            "k: 'data' must be msgpack bin");
  // msgpack-python < 1.0 sends bytes as raw str: read as the same bytes.
  const std::string npy = io::encode_npy(Array::from_vector<float>({1, 2}, {2}));
  EXPECT_TRUE(array_from_wire({{"__ndarray__", true}, {"data", npy}}, "k")
                  .equals(Array::from_vector<float>({1, 2}, {2})));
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
