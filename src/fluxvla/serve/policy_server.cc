#include "fluxvla/serve/policy_server.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <map>
#include <mutex>
#include <thread>

#include <fmt/format.h>

#include <zmq.hpp>
#include <zmq_addon.hpp>

#include "fluxvla/core/error.h"
#include "fluxvla/core/logging.h"
#include "fluxvla/core/timing.h"
#include "fluxvla/serve/curve.h"
#include "fluxvla/serve/protocol.h"

namespace fluxvla::serve {

using json = nlohmann::json;
using Clock = std::chrono::steady_clock;

namespace {

constexpr size_t kLatencyWindow = 1024;
constexpr auto kPollPeriod = std::chrono::milliseconds(100);

double ms_since(Clock::time_point t) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t).count();
}

// zmq::poll that treats a signal (EINTR: Ctrl-C while serving) as a timeout, so the loop sees
// the stop flag instead of an exception.
void poll(zmq::pollitem_t* items, size_t n) {
  try {
    zmq::poll(items, n, kPollPeriod);
  } catch (const zmq::error_t& e) {
    if (e.num() != EINTR) throw;
    for (size_t i = 0; i < n; ++i) items[i].revents = 0;
  }
}

std::string hex(const std::string& bytes) {
  static constexpr char kDigits[] = "0123456789abcdef";
  std::string out;
  for (unsigned char c : bytes) out += kDigits[c >> 4], out += kDigits[c & 15];
  return out;
}

// A queued predict_action or reset.
struct Job {
  std::vector<std::string> route;  // routing envelope, echoed back
  ReplyHeader header;
  Endpoint endpoint = Endpoint::kPredictAction;
  std::string session;
  PredictRequest predict;
  Clock::time_point received;
  double received_unix_s = 0;
  double decode_ms = 0;
  double deadline_ms = 0;  // 0: none
};

struct Session {
  std::unique_ptr<runtime::Policy> policy;
  uint64_t requests = 0;  // since the last reset: the seed of an unseeded request
  uint64_t last_used = 0;
};

// Fixed-size window of recent latencies for get_status percentiles.
class LatencyWindow {
 public:
  void add(double ms) {
    if (values_.size() < kLatencyWindow)
      values_.push_back(ms);
    else
      values_[next_] = ms;
    next_ = (next_ + 1) % kLatencyWindow;
  }
  json summary() const {
    if (values_.empty()) return {{"p50", 0.0}, {"p99", 0.0}, {"count", 0}};
    std::vector<double> sorted = values_;
    std::sort(sorted.begin(), sorted.end());
    return {{"p50", percentile_sorted(sorted, 0.5)},
            {"p99", percentile_sorted(sorted, 0.99)},
            {"count", sorted.size()}};
  }

 private:
  std::vector<double> values_;
  size_t next_ = 0;
};

}  // namespace

struct PolicyServer::Impl {
  PolicySessionFactory factory;
  PolicyServerOptions opt;
  zmq::context_t context{1};
  zmq::socket_t router{context, zmq::socket_type::router};
  zmq::socket_t replies{context,
                        zmq::socket_type::pull};  // the worker's answers, forwarded by the I/O thread
  std::string replies_endpoint;
  std::unique_ptr<zmq::socket_t> zap;
  std::string endpoint;
  json metadata;
  std::atomic<bool> stopping{false};
  Clock::time_point started = Clock::now();

  mutable std::mutex queue_mu;
  std::condition_variable queue_cv;
  std::deque<Job> queue;
  std::unique_ptr<runtime::Policy> first_session;  // made at construction, handed to the first client

  mutable std::mutex stats_mu;
  uint64_t total_requests = 0;
  std::map<std::string, uint64_t> requests_by_endpoint, errors_by_code;
  uint64_t predictions = 0;
  double infer_s_total = 0;
  LatencyWindow infer_ms, server_ms;
  std::atomic<int64_t> sessions{0};

  std::thread worker, zap_thread;
  ThreadPool decode_pool{1};  // with the I/O thread: two camera frames decode at once

  Impl(PolicySessionFactory f, PolicyServerOptions o) : factory(std::move(f)), opt(std::move(o)) {}

  // --- setup -----------------------------------------------------------------------------
  void validate_options() const {
    if (opt.queue_capacity < 1) throw ConfigError("serve: queue_capacity must be >= 1");
    if (opt.max_sessions < 1) throw ConfigError("serve: max_sessions must be >= 1");
    if (opt.max_message_bytes < 1024) throw ConfigError("serve: max_message_bytes must be >= 1024");
    if (opt.default_deadline_ms < 0) throw ConfigError("serve: default_deadline_ms must be >= 0");
    if (opt.secret_key.empty() && !opt.allowed_client_keys.empty())
      throw ConfigError("serve: an allow-list of client keys needs the server's secret key (--secret-key)");
    if (opt.secret_key.empty() && !is_loopback_endpoint(opt.bind) && !opt.allow_insecure_bind)
      throw ConfigError(fmt::format(
          "serve: refusing to bind {} without CURVE keys: anyone who can reach it could run the policy. Give "
          "--secret-key (fluxvla serve keygen) or pass --allow-insecure-bind to serve unencrypted and "
          "unauthenticated",
          opt.bind));
  }

  void bind_sockets() {
    if (!opt.secret_key.empty()) start_zap();
    router.set(zmq::sockopt::linger, 500);  // the last replies (kill's) still go out
    router.set(zmq::sockopt::maxmsgsize,
               std::max<int64_t>(2 * opt.max_message_bytes, opt.max_message_bytes + (1 << 20)));
    router.set(zmq::sockopt::sndhwm, 1000);
    if (!opt.secret_key.empty()) apply_curve_server(router.handle(), opt.secret_key);
    try {
      router.bind(opt.bind);
    } catch (const zmq::error_t& e) {
      throw IoError(fmt::format("serve: cannot bind {}: {}", opt.bind, e.what()));
    }
    endpoint = router.get(zmq::sockopt::last_endpoint);
    replies_endpoint = fmt::format("inproc://fluxvla-serve-replies-{}", static_cast<const void*>(this));
    replies.bind(replies_endpoint);
  }

  // RFC 27 (ZAP): one REP socket answering the CURVE handshakes of `router`.
  void start_zap() {
    zap = std::make_unique<zmq::socket_t>(context, zmq::socket_type::rep);
    zap->set(zmq::sockopt::linger, 0);
    zap->bind("inproc://zeromq.zap.01");
    zap_thread = std::thread([this] { zap_loop(); });
  }

  void zap_loop() {
    zmq::pollitem_t item{zap->handle(), 0, ZMQ_POLLIN, 0};
    while (!stopping.load()) {
      poll(&item, 1);
      if (!(item.revents & ZMQ_POLLIN)) continue;
      std::vector<zmq::message_t> frames;
      if (!zmq::recv_multipart(*zap, std::back_inserter(frames), zmq::recv_flags::dontwait)) continue;
      const auto text = [&](size_t i) { return i < frames.size() ? frames[i].to_string() : std::string(); };
      std::string user, status = "400", reason = "client key not allowed";
      if (text(5) == "CURVE" && frames.size() >= 7 && frames[6].size() == 32) {
        char z85[41];
        zmq_z85_encode(z85, frames[6].data<uint8_t>(), 32);
        user = z85;
        const auto& allowed = opt.allowed_client_keys;
        if (allowed.empty() || std::find(allowed.begin(), allowed.end(), user) != allowed.end())
          status = "200", reason = "OK";
        else
          log_warn("serve: refused a CURVE client from {} (key {} is not on the allow-list)", text(3), user);
      }
      std::array<zmq::const_buffer, 6> reply = {zmq::str_buffer("1.0"), zmq::buffer(text(1)),
                                                zmq::buffer(status),    zmq::buffer(reason),
                                                zmq::buffer(user),      zmq::const_buffer()};
      zmq::send_multipart(*zap, reply);
    }
  }

  // --- I/O thread --------------------------------------------------------------------------
  void send(const std::vector<std::string>& route, const std::string& payload) {
    for (const std::string& frame : route)
      router.send(zmq::buffer(frame), zmq::send_flags::sndmore | zmq::send_flags::dontwait);
    router.send(zmq::buffer(payload), zmq::send_flags::dontwait);
  }

  void count_error(ErrorCode code) {
    std::lock_guard lock(stats_mu);
    ++errors_by_code[to_string(code)];
  }

  void reply_error(const std::vector<std::string>& route, const ReplyHeader& h, ErrorCode code,
                   const std::string& message) {
    count_error(code);
    send(route, encode_error(h, code, message));
  }

  void io_loop() {
    std::array<zmq::pollitem_t, 2> items{zmq::pollitem_t{router.handle(), 0, ZMQ_POLLIN, 0},
                                         zmq::pollitem_t{replies.handle(), 0, ZMQ_POLLIN, 0}};
    while (!stopping.load()) {
      poll(items.data(), items.size());
      if (items[1].revents & ZMQ_POLLIN) forward_replies();
      if (items[0].revents & ZMQ_POLLIN) receive_requests();
    }
  }

  void forward_replies() {
    for (;;) {
      std::vector<zmq::message_t> parts;
      if (!zmq::recv_multipart(replies, std::back_inserter(parts), zmq::recv_flags::dontwait)) return;
      for (size_t i = 0; i < parts.size(); ++i)
        router.send(parts[i], (i + 1 < parts.size() ? zmq::send_flags::sndmore : zmq::send_flags::none) |
                                  zmq::send_flags::dontwait);
    }
  }

  void receive_requests() {
    for (int n = 0; n < 64; ++n) {
      std::vector<zmq::message_t> frames;
      if (!zmq::recv_multipart(router, std::back_inserter(frames), zmq::recv_flags::dontwait)) return;
      if (frames.size() < 2) continue;  // no payload: nothing to answer
      handle(frames);
    }
  }

  // A CURVE client on the allow-list (the ZAP handler set its key as the User-Id).
  bool authenticated(zmq::message_t& payload) const {
    if (opt.secret_key.empty() || opt.allowed_client_keys.empty()) return false;
    const char* user = zmq_msg_gets(payload.handle(), "User-Id");
    if (user == nullptr) return false;
    const auto& allowed = opt.allowed_client_keys;
    return std::find(allowed.begin(), allowed.end(), std::string(user)) != allowed.end();
  }

  // One request: size check, envelope, then answered here (control endpoints) or queued.
  void handle(std::vector<zmq::message_t>& frames) {
    Job job;
    job.received = Clock::now();
    job.received_unix_s = unix_seconds();
    zmq::message_t& payload = frames.back();
    for (size_t i = 0; i + 1 < frames.size(); ++i) job.route.push_back(frames[i].to_string());
    {
      std::lock_guard lock(stats_mu);
      ++total_requests;
    }
    if (static_cast<int64_t>(payload.size()) > opt.max_message_bytes) {
      try {  // for the reply's shape (v2: the id); the message is below ZeroMQ's hard cap
        (void)parse_envelope(payload.to_string_view(), &job.header);
      } catch (const RequestError&) {
      }
      reply_error(job.route, job.header, ErrorCode::kMessageTooLarge,
                  fmt::format("request of {} bytes exceeds the server's limit of {} bytes (--max-message-mb)",
                              payload.size(), opt.max_message_bytes));
      return;
    }
    try {
      const Envelope env = parse_envelope(payload.to_string_view(), &job.header);
      {
        std::lock_guard lock(stats_mu);
        ++requests_by_endpoint[to_string(env.endpoint)];
      }
      if (answer_here(job, env, payload)) return;
      if (env.endpoint == Endpoint::kPredictAction) job.predict = parse_predict(env, &decode_pool);
      job.endpoint = env.endpoint;
      job.session = !env.session.empty() ? "session:" + env.session : "connection:" + hex(job.route.front());
      job.deadline_ms = env.deadline_ms.value_or(opt.default_deadline_ms);
    } catch (const RequestError& e) {
      reply_error(job.route, job.header, e.code(), e.what());
      return;
    }
    job.decode_ms = ms_since(job.received);
    enqueue(std::move(job));
  }

  // ping / get_status / get_metadata / kill, answered on the I/O thread (also while the model
  // runs); false for the endpoints the worker runs. Throws RequestError(kForbidden) for kill.
  bool answer_here(const Job& job, const Envelope& env, zmq::message_t& payload) {
    ServerTiming timing;
    timing.received_unix_s = job.received_unix_s;
    timing.decode_ms = ms_since(job.received);
    json result;
    switch (env.endpoint) {
      case Endpoint::kPing: result = {{"status", "ok"}}; break;
      case Endpoint::kGetStatus: result = status_json(); break;
      case Endpoint::kGetMetadata: result = metadata; break;
      case Endpoint::kKill:
        if (!opt.allow_kill || !authenticated(payload))
          throw RequestError(ErrorCode::kForbidden,
                             opt.allow_kill ? "kill needs a CURVE client on the server's allow-list"
                                            : "kill is disabled on this server (fluxvla serve --allow-kill)");
        log_info("serve: kill from an authenticated client; stopping");
        stopping.store(true);
        result = {{"status", "ok"}};
        break;
      case Endpoint::kPredictAction:
      case Endpoint::kReset: return false;
    }
    send(job.route, encode_result(job.header, std::move(result), &timing));
    return true;
  }

  void enqueue(Job job) {
    {
      std::lock_guard lock(queue_mu);
      if (static_cast<int64_t>(queue.size()) < opt.queue_capacity) {
        queue.push_back(std::move(job));
        queue_cv.notify_one();
        return;
      }
    }
    reply_error(job.route, job.header, ErrorCode::kOverloaded,
                fmt::format("the request queue is full ({} waiting); retry later", opt.queue_capacity));
  }

  json status_json() const {
    json s = {{"status", "ok"}, {"uptime_s", ms_since(started) / 1e3}, {"protocol_versions", {1, 2}}};
    {
      std::lock_guard lock(queue_mu);
      s["queue_depth"] = queue.size();
    }
    s["queue_capacity"] = opt.queue_capacity;
    s["sessions"] = sessions.load();
    std::lock_guard lock(stats_mu);
    s["total_requests"] = total_requests;
    s["requests"] = requests_by_endpoint;
    s["errors"] = errors_by_code;
    s["predictions"] = predictions;
    s["avg_infer_time"] = predictions > 0 ? infer_s_total / static_cast<double>(predictions) : 0.0;
    s["infer_ms"] = infer_ms.summary();
    s["server_ms"] = server_ms.summary();
    return s;
  }

  // --- worker thread -----------------------------------------------------------------------
  void worker_loop() {
    zmq::socket_t out(context, zmq::socket_type::push);
    out.set(zmq::sockopt::linger, 0);
    out.connect(replies_endpoint);
    std::map<std::string, Session> by_key;
    uint64_t clock = 0;
    for (;;) {
      Job job;
      {
        std::unique_lock lock(queue_mu);
        queue_cv.wait_for(lock, kPollPeriod, [&] { return !queue.empty() || stopping.load(); });
        if (stopping.load()) return;
        if (queue.empty()) continue;
        job = std::move(queue.front());
        queue.pop_front();
      }
      const std::string reply = run_job(job, by_key, ++clock);
      for (const std::string& frame : job.route) out.send(zmq::buffer(frame), zmq::send_flags::sndmore);
      out.send(zmq::buffer(reply), zmq::send_flags::none);
    }
  }

  Session& session_for(const std::string& key, std::map<std::string, Session>& by_key, uint64_t clock) {
    auto it = by_key.find(key);
    if (it == by_key.end()) {
      if (static_cast<int64_t>(by_key.size()) >= opt.max_sessions) {
        auto lru = std::min_element(by_key.begin(), by_key.end(), [](const auto& a, const auto& b) {
          return a.second.last_used < b.second.last_used;
        });
        log_info("serve: {} sessions: evicting the least recently used ({})", by_key.size(), lru->first);
        by_key.erase(lru);
      }
      Session s;
      s.policy = first_session ? std::move(first_session) : factory();
      it = by_key.emplace(key, std::move(s)).first;
      sessions.store(static_cast<int64_t>(by_key.size()));
    }
    it->second.last_used = clock;
    return it->second;
  }

  std::string run_job(Job& job, std::map<std::string, Session>& by_key, uint64_t clock) {
    ServerTiming timing;
    timing.received_unix_s = job.received_unix_s;
    timing.decode_ms = job.decode_ms;
    timing.queue_ms = ms_since(job.received) - job.decode_ms;
    const auto fail = [&](ErrorCode code, const std::string& message) {
      count_error(code);
      return encode_error(job.header, code, message);
    };
    if (job.deadline_ms > 0 && ms_since(job.received) > job.deadline_ms)
      return fail(ErrorCode::kDeadlineExceeded,
                  fmt::format("waited {:.3f} ms in the server, past its deadline of {} ms; not run",
                              ms_since(job.received), job.deadline_ms));
    try {
      Session& session = session_for(job.session, by_key, clock);
      if (job.endpoint == Endpoint::kReset) {
        session.policy->reset();
        session.requests = 0;
        return encode_result(job.header, {{"status", "ok"}}, &timing);
      }
      runtime::PolicyRequest request = job.predict.policy;
      if (!job.predict.has_noise_seed) request.noise_seed = session.requests;
      ++session.requests;
      const Clock::time_point t0 = Clock::now();
      const runtime::PolicyOutput output = session.policy->predict(job.predict.observation, request);
      timing.infer_ms = ms_since(t0);
      if (output.actions.numel() == 0)
        return fail(ErrorCode::kPolicyError, "the policy gave up on this observation");
      std::string reply = encode_predict_reply(job.header, output, request.noise_seed, timing);
      std::lock_guard lock(stats_mu);
      ++predictions;
      infer_s_total += timing.infer_ms / 1e3;
      infer_ms.add(timing.infer_ms);
      server_ms.add(ms_since(job.received));
      return reply;
    } catch (const Error& e) {
      return fail(ErrorCode::kPolicyError, e.what());
    } catch (const std::exception& e) {
      return fail(ErrorCode::kInternal, e.what());
    }
  }
};

PolicyServer::PolicyServer(PolicySessionFactory factory, PolicyServerOptions options)
    : impl_(std::make_unique<Impl>(std::move(factory), std::move(options))) {
  Impl& s = *impl_;
  s.validate_options();
  if (!s.factory) throw InvalidArgument("PolicyServer: no session factory");
  s.first_session = s.factory();
  s.metadata = policy_info_to_json(s.first_session->info());
  for (const auto& [key, value] : s.opt.metadata.items()) s.metadata[key] = value;
  s.metadata["protocol_versions"] = {1, 2};
  s.metadata["status"] = "ok";
  s.bind_sockets();
  s.worker = std::thread([&s] { s.worker_loop(); });
}

PolicyServer::~PolicyServer() {
  stop();
  impl_->queue_cv.notify_all();
  if (impl_->worker.joinable()) impl_->worker.join();
  if (impl_->zap_thread.joinable()) impl_->zap_thread.join();
}

void PolicyServer::run() {
  Impl& s = *impl_;
  log_info("serve: {} on {} ({}; queue {}, max message {} MiB)", s.metadata.value("name", "policy"),
           s.endpoint,
           s.opt.secret_key.empty() ? "no encryption"
           : s.opt.allowed_client_keys.empty()
               ? "CURVE, any client key"
               : fmt::format("CURVE, {} allowed client keys", s.opt.allowed_client_keys.size()),
           s.opt.queue_capacity, static_cast<double>(s.opt.max_message_bytes) / (1 << 20));
  s.io_loop();
}

void PolicyServer::stop() { impl_->stopping.store(true); }

const std::string& PolicyServer::endpoint() const { return impl_->endpoint; }
const json& PolicyServer::metadata() const { return impl_->metadata; }
json PolicyServer::status() const { return impl_->status_json(); }

}  // namespace fluxvla::serve
