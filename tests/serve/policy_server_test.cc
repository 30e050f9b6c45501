// PolicyServer + RemotePolicy on loopback with a scripted policy whose answer encodes its inputs
// (state, seed, session history, RTC prefix), so each test can tell whose request was answered
// and with what. Covers both protocol versions, structured errors for malformed / truncated /
// oversized / wrongly typed requests (the server keeps serving), deadlines, the bounded queue,
// sessions and reset, 16 concurrent clients, CURVE with an allow-list, kill, the non-loopback
// refusal, and a client surviving a server restart.
#include <atomic>
#include <chrono>
#include <thread>

#include <gtest/gtest.h>

#include <zmq.hpp>

#include "fluxvla/core/error.h"
#include "fluxvla/io/npy.h"
#include "fluxvla/serve/curve.h"
#include "fluxvla/serve/policy_server.h"
#include "fluxvla/serve/protocol.h"
#include "fluxvla/serve/remote_policy.h"
#include "fluxvla/serve/wire_codec.h"
#include "test_support.h"

namespace fluxvla::serve {
namespace {

using json = nlohmann::json;
using PolicyServerTest = testing::FluxvlaTest;
constexpr int64_t kH = 4, kD = 2;

// actions[i][j] = state[0] + i + 10 j + 100 * (history length) + 1000 * seed + prefix[0][0].
class ScriptedPolicy final : public runtime::Policy {
 public:
  explicit ScriptedPolicy(int sleep_ms = 0) : sleep_ms_(sleep_ms) {
    info_.name = "scripted";
    info_.action_horizon = kH;
    info_.action_dim = kD;
    info_.model_action_dim = kD;
    info_.fps = 10;
    info_.cameras = {"agentview"};
    info_.rtc.prefix = true;
  }
  const runtime::PolicyInfo& info() const override { return info_; }
  void reset() override { history_ = 0; }
  runtime::PolicyOutput predict(const Sample& obs, const runtime::PolicyRequest& request) override {
    if (sleep_ms_ > 0) std::this_thread::sleep_for(std::chrono::milliseconds(sleep_ms_));
    const float s0 = obs.array("observation.state").span<float>()[0];
    ++history_;
    const float prefix0 =
        request.rtc.route == runtime::RtcRoute::kNone ? 0.f : request.rtc.prefix.span<float>()[0];
    runtime::PolicyOutput out;
    out.actions = Array::zeros(DType::kFloat32, {kH, kD});
    auto a = out.actions.mutable_span<float>();
    for (int64_t i = 0; i < kH; ++i)
      for (int64_t j = 0; j < kD; ++j)
        a[static_cast<size_t>(i * kD + j)] = s0 + static_cast<float>(i + 10 * j + 100 * history_) +
                                             1000.f * static_cast<float>(request.noise_seed) + prefix0;
    out.model_actions = out.actions.copy();
    out.timing.model_s = 0.001;
    return out;
  }

 private:
  runtime::PolicyInfo info_;
  int sleep_ms_;
  int history_ = 0;
};

// A server on its own thread, stopped and joined on destruction.
struct RunningServer {
  explicit RunningServer(PolicyServerOptions o, int sleep_ms = 0)
      : server([sleep_ms] { return std::make_unique<ScriptedPolicy>(sleep_ms); }, std::move(o)),
        thread([this] { server.run(); }) {}
  ~RunningServer() {
    server.stop();
    thread.join();
  }
  PolicyServer server;
  std::thread thread;
};

PolicyServerOptions loopback() {
  PolicyServerOptions o;
  o.bind = "tcp://127.0.0.1:*";
  return o;
}

Sample observation(float state0) {
  Sample s;
  s.set("observation.state", Array::from_vector<float>({state0, 0.f}, {2}));
  s.set("observation.images.agentview", Array::zeros(DType::kUInt8, {8, 8, 3}));
  s.set("task", std::string("lift the cube"));
  return s;
}

float first_action(const runtime::PolicyOutput& out) { return out.actions.span<float>()[0]; }

// One raw request over a fresh REQ socket; the decoded reply (no error check).
json raw_request(const std::string& endpoint, const std::string& payload, int timeout_ms = 3000) {
  RequestClient c(endpoint, {.timeout_ms = timeout_ms, .retries = 1});
  return decode_message(c.request(payload), "reply");
}

std::string v1_predict(const Sample& obs) {
  const std::string obs_bytes = encode_message(sample_to_wire(obs, {.jpeg_images = true}));
  return encode_message(
      {{"endpoint", "predict_action"},
       {"data",
        {{"obs_data", json::binary(std::vector<uint8_t>(obs_bytes.begin(), obs_bytes.end()))},
         {"unnorm_key", "lift_cube"}}}});
}

TEST_F(PolicyServerTest, AnswersVersionOneExactlyAsTheOriginalSchema) {
  RunningServer s(loopback());
  EXPECT_EQ(raw_request(s.server.endpoint(), encode_message({{"endpoint", "ping"}})),
            json({{"status", "ok"}}));
  const json reply = raw_request(s.server.endpoint(), v1_predict(observation(0.5f)));
  ASSERT_TRUE(reply.contains("action_data")) << reply.dump();
  ASSERT_TRUE(reply["infer_time"].is_number());
  const auto& bin = reply["action_data"].get_binary();
  const Array chunk = io::decode_npy(std::span<const uint8_t>(bin.data(), bin.size()), "action_data");
  EXPECT_EQ(chunk.shape(), (Shape{1, kH, kD}));
  // First request of the connection: seed 0, history 1.
  EXPECT_FLOAT_EQ(chunk.span<float>()[0], 0.5f + 100.f);
  EXPECT_FLOAT_EQ(chunk.span<float>()[kH * kD - 1], 0.5f + 3 + 10 + 100.f);
  const json status = raw_request(s.server.endpoint(), encode_message({{"endpoint", "get_status"}}));
  EXPECT_EQ(status["status"], "ok");
  EXPECT_GE(status["total_requests"].get<int>(), 3);
  EXPECT_EQ(status["predictions"], 1);
  EXPECT_TRUE(status["uptime_s"].is_number());
  EXPECT_TRUE(status["avg_infer_time"].is_number());
  // No endpoint: predict_action.
  const json implicit =
      raw_request(s.server.endpoint(), encode_message({{"data", {{"obs_data", json::binary({})}}}}));
  EXPECT_EQ(implicit["code"], "bad_request") << implicit.dump();
}

TEST_F(PolicyServerTest, RemotePolicyRoundTripsSeedsRtcAndSessions) {
  RunningServer s(loopback());
  RemotePolicyOptions o;
  o.endpoint = s.server.endpoint();
  RemotePolicy a(o), b(o);
  EXPECT_EQ(a.info().action_horizon, kH);
  EXPECT_EQ(a.info().action_dim, kD);
  EXPECT_EQ(a.info().cameras, std::vector<std::string>{"agentview"});
  EXPECT_TRUE(a.info().rtc.prefix);
  EXPECT_EQ(a.metadata()["protocol_versions"], json({1, 2}));

  runtime::PolicyRequest r;
  r.noise_seed = 3;
  EXPECT_FLOAT_EQ(first_action(a.predict(observation(1), r)), 1 + 100 + 3000);
  EXPECT_FLOAT_EQ(first_action(a.predict(observation(1), r)), 1 + 200 + 3000);  // a's history grows
  EXPECT_FLOAT_EQ(first_action(b.predict(observation(2), r)), 2 + 100 + 3000);  // b has its own session
  a.reset();
  EXPECT_FLOAT_EQ(first_action(a.predict(observation(1), r)), 1 + 100 + 3000);

  r.rtc.route = runtime::RtcRoute::kPrefix;
  r.rtc.prefix = Array::from_vector<float>(std::vector<float>(kH * kD, 0.25f), {kH, kD});
  r.rtc.prefix_length = 2;
  const runtime::PolicyOutput out = b.predict(observation(2), r);
  EXPECT_FLOAT_EQ(first_action(out), 2 + 200 + 3000 + 0.25f);
  EXPECT_EQ(out.model_actions.shape(), (Shape{kH, kD}));
  EXPECT_GT(out.timing.model_s, 0);
  ASSERT_EQ(b.profile().size(), 2u);
  EXPECT_GT(b.profile().back().payload_kb, 0);
  EXPECT_GE(b.profile().back().roundtrip_ms, b.profile().back().server_infer_ms);
  const json summary = b.profile_summary();
  EXPECT_EQ(summary["requests"], 2);
  EXPECT_TRUE(summary["network_ms"]["p99"].is_number());
}

TEST_F(PolicyServerTest, MalformedRequestsGetStructuredErrorsAndTheServerKeepsServing) {
  PolicyServerOptions o = loopback();
  o.max_message_bytes = 4096;
  RunningServer s(o);
  const std::string& ep = s.server.endpoint();
  const std::string good = encode_message({{"version", 2}, {"id", 7}, {"endpoint", "ping"}});
  const auto code = [&](const std::string& payload) {
    const json r = raw_request(ep, payload);
    EXPECT_TRUE(r["error"].is_string()) << r.dump();
    return r.value("code", "");
  };
  EXPECT_EQ(code("\xc1\xc1 not msgpack"), "bad_request");
  EXPECT_EQ(code(good.substr(0, good.size() - 3)), "bad_request");      // truncated
  EXPECT_EQ(code(encode_message(json::array({1, 2}))), "bad_request");  // not a map... (arrays throw)
  EXPECT_EQ(code(encode_message({{"endpoint", 5}})), "bad_request");    // wrong type
  EXPECT_EQ(code(encode_message({{"endpoint", "teleport"}})), "unknown_endpoint");
  EXPECT_EQ(code(encode_message({{"version", 9}, {"endpoint", "ping"}})), "unsupported_version");
  EXPECT_EQ(code(encode_message({{"endpoint", "predict_action"}, {"data", {{"obs_data", 5}}}})),
            "bad_request");
  EXPECT_EQ(code(std::string(5000, 'x')), "message_too_large");
  // A corrupt npy inside the observation: named.
  const json corrupt = {
      {"version", 2},
      {"id", 8},
      {"endpoint", "predict_action"},
      {"data",
       {{"observation",
         {{"observation.state", {{"__ndarray__", true}, {"data", json::binary({1, 2, 3})}}}}}}}};
  const json r = raw_request(ep, encode_message(corrupt));
  EXPECT_EQ(r["code"], "bad_request");
  EXPECT_EQ(r["status"], "error");
  EXPECT_EQ(r["id"], 8);
  EXPECT_NE(r["error"].get<std::string>().find("observation.state"), std::string::npos) << r.dump();
  // A well-formed request the policy refuses (no state): policy_error, named.
  json no_state = corrupt;
  no_state["data"]["observation"] = {{"task", "x"}};
  const json refused = raw_request(ep, encode_message(no_state));
  EXPECT_EQ(refused["code"], "policy_error");
  EXPECT_NE(refused["error"].get<std::string>().find("observation.state"), std::string::npos)
      << refused.dump();
  // Still serving, and the v2 reply echoes the id.
  const json pong = raw_request(ep, good);
  EXPECT_EQ(pong["status"], "ok");
  EXPECT_EQ(pong["id"], 7);
  const json status = s.server.status();
  EXPECT_EQ(status["errors"]["bad_request"], 6);
  EXPECT_EQ(status["errors"]["message_too_large"], 1);
}

// Requests sent at once from DEALER sockets (no REQ lock-step), replies collected; the first one
// `head_start_ms` before the others.
std::vector<json> burst(const std::string& endpoint, const std::vector<std::string>& payloads,
                        int head_start_ms = 0) {
  zmq::context_t ctx;
  std::vector<zmq::socket_t> sockets;
  for (size_t i = 0; i < payloads.size(); ++i) {
    sockets.emplace_back(ctx, zmq::socket_type::dealer);
    sockets.back().set(zmq::sockopt::linger, 0);
    sockets.back().set(zmq::sockopt::rcvtimeo, 5000);
    sockets.back().connect(endpoint);
  }
  for (size_t i = 0; i < payloads.size(); ++i) {
    sockets[i].send(zmq::message_t(), zmq::send_flags::sndmore);
    sockets[i].send(zmq::buffer(payloads[i]));
    if (i == 0 && head_start_ms > 0) std::this_thread::sleep_for(std::chrono::milliseconds(head_start_ms));
  }
  std::vector<json> replies;
  for (auto& sock : sockets) {
    zmq::message_t delimiter, body;
    if (!sock.recv(delimiter) || !sock.recv(body)) {
      replies.push_back(nullptr);
      continue;
    }
    replies.push_back(decode_message(body.to_string_view(), "reply"));
  }
  return replies;
}

std::string v2_predict(uint64_t id, float state0, double deadline_ms = 0) {
  runtime::PolicyRequest r;
  return encode_request(Endpoint::kPredictAction, id, "burst", predict_data(observation(state0), r, false),
                        deadline_ms > 0 ? std::optional<double>(deadline_ms) : std::nullopt);
}

TEST_F(PolicyServerTest, ExpiredRequestsAreAnsweredNotRunAndTheQueueIsBounded) {
  PolicyServerOptions o = loopback();
  o.queue_capacity = 3;
  RunningServer s(o, /*sleep_ms=*/60);
  std::vector<std::string> payloads;
  payloads.push_back(v2_predict(1, 0));  // runs: no deadline, 60 ms
  for (uint64_t i = 1; i < 6; ++i) payloads.push_back(v2_predict(i + 1, 0, /*deadline_ms=*/30));
  const std::vector<json> replies = burst(s.server.endpoint(), payloads, /*head_start_ms=*/20);
  int ok = 0, expired = 0, overloaded = 0;
  for (const json& r : replies) {
    ASSERT_FALSE(r.is_null()) << "a request got no reply";
    if (r["status"] == "ok")
      ++ok;
    else if (r["code"] == "deadline_exceeded")
      ++expired;
    else if (r["code"] == "overloaded")
      ++overloaded;
    else
      ADD_FAILURE() << r.dump();
  }
  // The first runs (60 ms); those queued behind it wait > 30 ms and expire; with it running and
  // 3 queued, the other 2 are refused (>= 1 each: a loaded machine may stretch the burst).
  EXPECT_GE(ok, 1);
  EXPECT_GE(expired, 1);
  EXPECT_GE(overloaded, 1);
  EXPECT_EQ(ok + expired + overloaded, 6);
  EXPECT_EQ(s.server.status()["predictions"], ok);
}

TEST_F(PolicyServerTest, SixteenConcurrentClientsGetTheirOwnAnswers) {
  RunningServer s(loopback());
  std::atomic<int> wrong{0};
  std::vector<std::thread> clients;
  for (int c = 0; c < 16; ++c) {
    clients.emplace_back([&, c] {
      RemotePolicyOptions o;
      o.endpoint = s.server.endpoint();
      RemotePolicy p(o);
      for (int k = 0; k < 10; ++k) {
        runtime::PolicyRequest r;
        r.noise_seed = static_cast<uint64_t>(k);
        const float want =
            static_cast<float>(c) + 100.f * static_cast<float>(k + 1) + 1000.f * static_cast<float>(k);
        if (first_action(p.predict(observation(static_cast<float>(c)), r)) != want) ++wrong;
      }
    });
  }
  for (auto& t : clients) t.join();
  EXPECT_EQ(wrong.load(), 0);
  EXPECT_EQ(s.server.status()["sessions"], 16);
}

TEST_F(PolicyServerTest, CurveAdmitsOnlyAllowedClientKeys) {
  expect_warnings();  // the refused client is logged
  const CurveKeyPair server = generate_curve_keypair(), allowed = generate_curve_keypair(),
                     stranger = generate_curve_keypair();
  EXPECT_EQ(curve_public_key(server.secret_key), server.public_key);
  PolicyServerOptions o = loopback();
  o.secret_key = server.secret_key;
  o.allowed_client_keys = {allowed.public_key};
  RunningServer s(o);
  RemotePolicyOptions ro;
  ro.endpoint = s.server.endpoint();
  ro.client = {.timeout_ms = 3000,
               .retries = 1,
               .server_public_key = server.public_key,
               .client_public_key = allowed.public_key,
               .client_secret_key = allowed.secret_key};
  RemotePolicy ok(ro);
  EXPECT_FLOAT_EQ(first_action(ok.predict(observation(1), {})), 101);

  ro.client.timeout_ms = 400;
  ro.client.client_public_key = stranger.public_key;
  ro.client.client_secret_key = stranger.secret_key;
  EXPECT_THROW(RemotePolicy{ro}, IoError);  // no reply: the handshake was refused
  ro.client.server_public_key = ro.client.client_public_key = ro.client.client_secret_key = "";
  EXPECT_THROW(RemotePolicy{ro}, IoError);            // plain text to a CURVE server: no reply
  ro.client.server_public_key = stranger.public_key;  // the wrong server key
  ro.client.client_public_key = allowed.public_key;
  ro.client.client_secret_key = allowed.secret_key;
  EXPECT_THROW(RemotePolicy{ro}, IoError);
}

TEST_F(PolicyServerTest, KillNeedsTheFlagAndAnAllowedClient) {
  {
    RunningServer s(loopback());
    const json r = raw_request(s.server.endpoint(), encode_message({{"endpoint", "kill"}}));
    EXPECT_EQ(r["code"], "forbidden");
    EXPECT_NE(r["error"].get<std::string>().find("--allow-kill"), std::string::npos);
  }
  const CurveKeyPair server = generate_curve_keypair(), client = generate_curve_keypair();
  PolicyServerOptions o = loopback();
  o.allow_kill = true;
  o.secret_key = server.secret_key;
  o.allowed_client_keys = {client.public_key};
  PolicyServer killable([] { return std::make_unique<ScriptedPolicy>(); }, o);
  std::thread t([&] { killable.run(); });  // returns by itself after the kill
  RequestClient c(killable.endpoint(), {.timeout_ms = 3000,
                                        .retries = 1,
                                        .server_public_key = server.public_key,
                                        .client_public_key = client.public_key,
                                        .client_secret_key = client.secret_key});
  EXPECT_EQ(decode_message(c.request(encode_message({{"endpoint", "kill"}})), "kill")["status"], "ok");
  t.join();
}

TEST_F(PolicyServerTest, RefusesANonLoopbackBindWithoutKeys) {
  PolicyServerOptions o;
  o.bind = "tcp://0.0.0.0:*";
  try {
    PolicyServer s([] { return std::make_unique<ScriptedPolicy>(); }, o);
    FAIL() << "bound 0.0.0.0 without keys";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("--allow-insecure-bind"), std::string::npos) << e.what();
  }
  EXPECT_TRUE(is_loopback_endpoint("tcp://127.0.0.1:5555"));
  EXPECT_TRUE(is_loopback_endpoint("tcp://localhost:5555"));
  EXPECT_TRUE(is_loopback_endpoint("tcp://[::1]:5555"));
  EXPECT_TRUE(is_loopback_endpoint("ipc:///tmp/x"));
  EXPECT_FALSE(is_loopback_endpoint("tcp://0.0.0.0:5555"));
  EXPECT_FALSE(is_loopback_endpoint("tcp://*:5555"));
  EXPECT_FALSE(is_loopback_endpoint("tcp://10.0.0.2:5555"));
  EXPECT_FALSE(is_loopback_endpoint("tcp://eth0:5555"));
}

TEST_F(PolicyServerTest, ClientSurvivesAServerRestart) {
  std::string endpoint;
  RemotePolicyOptions ro;
  std::unique_ptr<RemotePolicy> client;
  {
    RunningServer first(loopback());
    endpoint = first.server.endpoint();
    ro.endpoint = endpoint;
    ro.client = {.timeout_ms = 500, .retries = 8};
    client = std::make_unique<RemotePolicy>(ro);
    EXPECT_FLOAT_EQ(first_action(client->predict(observation(1), {})), 101);
  }
  // The server is gone; a new one comes up on the same port while the client is retrying.
  std::unique_ptr<RunningServer> second;
  std::thread restart([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(700));
    PolicyServerOptions o;
    o.bind = endpoint;
    second = std::make_unique<RunningServer>(o);
  });
  const runtime::PolicyOutput out = client->predict(observation(1), {});
  restart.join();
  EXPECT_FLOAT_EQ(first_action(out), 101);  // a new server: a new session
  EXPECT_GE(client->profile_summary()["reconnects"].get<int>(), 1);
}

TEST_F(PolicyServerTest, CurveKeysFilesRoundTripAndBadKeysAreNamed) {
  testing::TempDir tmp;
  const auto& dir = tmp.path();
  const CurveKeyPair pair = generate_curve_keypair();
  write_curve_keypair(dir, "robot", pair);
  EXPECT_EQ(read_curve_key(dir / "robot.key"), pair.public_key);
  EXPECT_EQ(read_curve_key(dir / "robot.key_secret"), pair.secret_key);
  EXPECT_EQ(read_curve_allow_list(dir), std::vector<std::string>{pair.public_key});
  EXPECT_THROW(write_curve_keypair(dir, "robot", pair), InvalidArgument);
  // '#' is a Z85 digit: a key starting with it is a key, not a comment.
  const std::string hash_key = "#" + pair.public_key.substr(1);
  tmp.write("hash/k.key", "# a comment\n" + hash_key + "\n");
  EXPECT_EQ(read_curve_key(dir / "hash/k.key"), hash_key);
  tmp.write("bad.key", "# comment\nnot-a-key\n");
  FLUXVLA_EXPECT_THROW_WITH(read_curve_allow_list(dir), FormatError, "bad.key:2");
}

}  // namespace
}  // namespace fluxvla::serve
