#include "fluxvla/eval/env_bridge.h"

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <thread>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/core/logging.h"
#include "fluxvla/core/process.h"
#include "fluxvla/core/text.h"
#include "fluxvla/eval/closed_loop_evaluator.h"
#include "fluxvla/serve/wire_codec.h"

namespace fluxvla::eval {

namespace fs = std::filesystem;
using json = nlohmann::json;
using ojson = nlohmann::ordered_json;

json bridge_call(serve::RequestClient& client, const std::string& what, const json& data) {
  json request = {{"endpoint", what}};
  if (!data.is_null()) request["data"] = data;
  const std::string where = fmt::format("env bridge {} '{}' reply", client.endpoint(), what);
  json reply = serve::decode_message(client.request(serve::encode_message(request)), where);
  if (const auto e = reply.find("error"); e != reply.end()) {
    const std::string code = e->is_object() ? e->value("code", "error") : "error";
    const std::string message = e->is_object() ? e->value("message", e->dump()) : e->dump();
    const std::string text =
        fmt::format("env bridge {} '{}': {}: {}", client.endpoint(), what, code, message);
    if (code == "env_error" && what == "step") throw EnvStepError(text);
    throw Error(text);
  }
  return reply;
}

namespace {

template <class T>
T field(const json& j, const char* key, const std::string& where) {
  const auto it = j.find(key);
  if (it == j.end()) throw FormatError(fmt::format("{}: missing '{}'", where, key));
  try {
    return it->get<T>();
  } catch (const json::exception& e) {
    throw FormatError(fmt::format("{}: '{}' has the wrong type ({})", where, key, e.what()));
  }
}

}  // namespace

BridgeEvalEnv::BridgeEvalEnv(std::shared_ptr<serve::RequestClient> client, const json& spec, std::string task,
                             std::map<std::string, std::string> observation_keys)
    : client_(std::move(client)), task_(std::move(task)), keys_(std::move(observation_keys)) {
  const std::string where = fmt::format("env bridge {} spec", client_->endpoint());
  info_.name = task_;
  info_.suite = spec.value("suite", std::string("bridge"));
  info_.action_dim = field<int64_t>(spec, "action_dim", where);
  info_.horizon = field<int64_t>(spec, "horizon", where);
  info_.control_hz = field<double>(spec, "control_hz", where);
  if (info_.action_dim < 1 || info_.horizon < 1 || !(info_.control_hz > 0))
    throw FormatError(fmt::format("{}: action_dim, horizon and control_hz must be positive", where));
  const json observation = spec.value("observation", json::object());  // kept alive for the loop
  for (const auto& [key, value] : observation.items()) {
    const std::string name = keys_.count(key) ? keys_.at(key) : key;
    static constexpr std::string_view kPrefix = "observation.images.";
    if (name.rfind(kPrefix, 0) == 0) info_.video_cameras.push_back(name.substr(kPrefix.size()));
  }
}

void BridgeEvalEnv::take_observation(const json& reply, const std::string& where) {
  const auto it = reply.find("observation");
  if (it == reply.end()) throw FormatError(fmt::format("{}: missing 'observation'", where));
  Sample raw = serve::sample_from_wire(*it, where + " observation");
  Sample obs;
  for (const auto& [key, value] : raw) obs.set(keys_.count(key) ? keys_.at(key) : key, value);
  if (!instruction_.empty() && !obs.contains("task")) obs.set("task", instruction_);
  observation_ = std::move(obs);
}

void BridgeEvalEnv::reset(uint64_t seed) {
  const json reply = bridge_call(*client_, "reset", {{"task", task_}, {"seed", seed}});
  instruction_ = reply.value("instruction", std::string());
  take_observation(reply, fmt::format("env bridge {} reset", client_->endpoint()));
  started_ = true;
}

void BridgeEvalEnv::observe(Sample* out) {
  if (!started_) throw InvalidArgument("BridgeEvalEnv: observe() before reset()");
  *out = observation_;
}

EvalStep BridgeEvalEnv::step(std::span<const double> action) {
  if (static_cast<int64_t>(action.size()) != info_.action_dim) {
    throw InvalidArgument(fmt::format("env bridge task '{}': action has {} values, the env takes {}", task_,
                                      action.size(), info_.action_dim));
  }
  const Array a = Array::from_vector(std::vector<double>(action.begin(), action.end()),
                                     {static_cast<int64_t>(action.size())});
  const json reply = bridge_call(*client_, "step", {{"action", serve::array_to_wire(a)}});
  const std::string where = fmt::format("env bridge {} step", client_->endpoint());
  take_observation(reply, where);
  EvalStep s;
  s.reward = field<double>(reply, "reward", where);
  s.success = field<bool>(reply, "success", where);
  s.done = field<bool>(reply, "done", where) || s.success;
  return s;
}

void BridgeEvalEnv::frame(const std::string& camera, Array* rgb) {
  const std::string key = "observation.images." + camera;
  if (!observation_.contains(key)) {
    throw ConfigError(fmt::format("env bridge task '{}': no observation image '{}' for videos (has: {})",
                                  task_, key, join(observation_.keys())));
  }
  *rgb = observation_.array(key);
}

std::string BridgeEvalEnv::state_digest() const {
  Fnv1a h;
  for (const auto& [key, value] : observation_) {
    h.add(key.data(), key.size());
    if (const Array* a = std::get_if<Array>(&value)) h.add(a->raw(), a->nbytes());
  }
  return h.hex();
}

namespace {

struct EnvBridgeOptions {
  std::vector<std::string> tasks;
  std::string endpoint;
  std::vector<std::string> server;
  int64_t timeout_ms = 120000;
  int64_t startup_timeout_ms = 120000;
  std::map<std::string, std::string> observation_keys;
  ClosedLoopOptions common;

  template <class V>
  void visit(V& v) {
    v.field("tasks", &tasks, "Tasks the server offers to evaluate (empty: every task of its spec).");
    v.field("endpoint", &endpoint,
            "A running env server (tcp://127.0.0.1:5600, ipc://...); one worker then.");
    v.field(
        "server", &server,
        "Command launching one env server per worker; \"{endpoint}\" is replaced by that worker's "
        "ipc:// socket (e.g. [python, tools/envbridge/envbridge_server.py, --bind, \"{endpoint}\", --env, "
        "gym_aloha:AlohaTransferCube-v0]).");
    v.field("timeout_ms", &timeout_ms, "Per request (a step is never retried).");
    v.field("startup_timeout_ms", &startup_timeout_ms,
            "How long a launched server may take to answer `spec`.");
    v.field("observation_keys", &observation_keys,
            "Env observation key -> policy key (e.g. {agent_pos: observation.state, "
            "pixels.top: observation.images.top}).");
    common.visit(v);
  }
  void validate() const {
    if (endpoint.empty() == server.empty())
      throw ConfigError(
          "endpoint / server: set exactly one (a running server, or the command that launches one)");
    if (!server.empty() && std::none_of(server.begin(), server.end(),
                                        [](const std::string& a) { return a.find("{endpoint}") != a.npos; }))
      throw ConfigError("server: the command must contain \"{endpoint}\" (where the server binds)");
    if (timeout_ms < 1 || startup_timeout_ms < 1) throw ConfigError("timeout_ms: must be >= 1");
    common.validate();
  }
};

// A launched env server: killed (after a polite `close`) when the worker is done with it.
class ServerProcess {
 public:
  ServerProcess(std::vector<std::string> argv, const std::string& endpoint) {
    for (std::string& a : argv) {
      for (size_t p = a.find("{endpoint}"); p != std::string::npos; p = a.find("{endpoint}"))
        a.replace(p, 10, endpoint);
    }
    try {
      pid_ = spawn_process(argv);
    } catch (const IoError& e) {
      throw IoError(fmt::format("env bridge: {}", e.what()));
    }
    command_ = join(argv, " ");
  }
  ~ServerProcess() {
    if (pid_ <= 0) return;
    for (int i = 0; i < 50; ++i) {
      int st = 0;
      if (waitpid(pid_, &st, WNOHANG) == pid_) return;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    ::kill(pid_, SIGKILL);
    int st = 0;
    waitpid(pid_, &st, 0);
  }
  // Non-empty when the server already exited (with how).
  std::string exited() {
    int st = 0;
    if (waitpid(pid_, &st, WNOHANG) != pid_) return "";
    pid_ = -1;
    return WIFSIGNALED(st) ? fmt::format("killed by signal {}", WTERMSIG(st))
                           : fmt::format("exit status {}", WEXITSTATUS(st));
  }
  const std::string& command() const { return command_; }

 private:
  pid_t pid_ = -1;
  std::string command_;
};

// A worker's connection: the optional server process and the client; `close` on destruction.
struct BridgeConnection {
  std::unique_ptr<ServerProcess> server;
  std::shared_ptr<serve::RequestClient> client;
  json spec;
  ~BridgeConnection() {
    if (!client || !server) return;  // a server we did not launch is left running
    try {
      serve::RequestClient bye(client->endpoint(), {.timeout_ms = 2000, .retries = 1});
      bridge_call(bye, "close", nullptr);
    } catch (const std::exception&) {
      // Best effort: the server is killed by ServerProcess's destructor anyway.
    }
  }
};

std::shared_ptr<BridgeConnection> connect_bridge(const EnvBridgeOptions& o, const fs::path& workers_dir,
                                                 int64_t worker) {
  auto c = std::make_shared<BridgeConnection>();
  std::string endpoint = o.endpoint;
  if (!o.server.empty()) {
    // Why not under the output folder: ipc:// paths are limited to ~107 characters.
    (void)workers_dir;
    endpoint = fmt::format("ipc://{}", (fs::temp_directory_path() /
                                        fmt::format("fluxvla-envbridge-{}-{}.sock", ::getpid(), worker))
                                           .string());
    c->server = std::make_unique<ServerProcess>(o.server, endpoint);
  }
  // The first `spec` waits for the server to come up (REQ connects lazily; the request queues).
  serve::RequestClient first(endpoint, {.timeout_ms = static_cast<int>(o.startup_timeout_ms), .retries = 1});
  try {
    c->spec = bridge_call(first, "spec", nullptr);
  } catch (const IoError& e) {
    c->client.reset();
    const std::string how = c->server ? c->server->exited() : "";
    throw IoError(fmt::format(
        "env bridge: no `spec` reply from {}{}: {}", endpoint,
        how.empty() ? "" : fmt::format(" (the server '{}' {})", c->server->command(), how), e.what()));
  }
  if (c->spec.value("protocol", 0) != 1)
    throw FormatError(fmt::format("env bridge {}: protocol {} (this engine speaks 1)", endpoint,
                                  c->spec.value("protocol", 0)));
  c->client = std::make_shared<serve::RequestClient>(
      endpoint, serve::RequestClientOptions{.timeout_ms = static_cast<int>(o.timeout_ms), .retries = 1});
  return c;
}

class EnvBridgeEvaluator final : public ClosedLoopEvaluator {
 public:
  using Options = EnvBridgeOptions;
  explicit EnvBridgeEvaluator(Options o)
      : ClosedLoopEvaluator("EnvBridgeEvaluator", o.common), o_(std::move(o)) {}

 protected:
  std::vector<TaskRef> resolve_tasks(const Registry&, const EvalContext& ctx) override {
    if (!o_.endpoint.empty() && ctx.workers.value_or(common().workers) > 1)
      throw ConfigError(
          "EnvBridgeEvaluator: one running `endpoint` serves one worker; use `server` for more");
    // Ask a server for its spec in the parent (a launched one is closed again): the task list and
    // rate fix the plan before any worker starts.
    const json spec = connect_bridge(o_, ctx.out_dir / "workers", 999)->spec;
    const auto offered = spec.value("tasks", std::vector<std::string>());
    std::vector<std::string> wanted = o_.tasks.empty() ? offered : o_.tasks;
    std::vector<TaskRef> refs;
    for (const std::string& t : wanted) {
      if (std::find(offered.begin(), offered.end(), t) == offered.end()) {
        throw ConfigError(fmt::format("eval.tasks: the env server offers no task '{}' (it has: {}){}", t,
                                      join(offered), did_you_mean(t, offered)));
      }
      refs.push_back({t, spec.value("suite", std::string("bridge")), spec.value("env", std::string("bridge")),
                      spec.value("control_hz", 0.0)});
    }
    return refs;
  }

  std::unique_ptr<EvalEnv> make_env(int64_t index, const std::vector<std::string>& policy_cameras,
                                    std::pair<int, int>, int64_t worker, const EvalContext& ctx) override {
    if (!connection_) connection_ = connect_bridge(o_, ctx.out_dir / "workers", worker);
    const std::string task =
        o_.tasks.empty()
            ? connection_->spec.value("tasks", std::vector<std::string>()).at(static_cast<size_t>(index))
            : o_.tasks.at(static_cast<size_t>(index));
    auto env =
        std::make_unique<BridgeEvalEnv>(connection_->client, connection_->spec, task, o_.observation_keys);
    for (const std::string& cam : policy_cameras) {
      const auto& have = env->info().video_cameras;
      if (std::find(have.begin(), have.end(), cam) == have.end()) {
        throw ConfigError(
            fmt::format("env bridge task '{}' has no camera '{}' that the policy reads (it has: {}); "
                        "map it with observation_keys",
                        task, cam, join(have)));
      }
    }
    return env;
  }

  ojson describe() const override {
    return {{"bridge", o_.endpoint.empty() ? join(o_.server, " ") : o_.endpoint},
            {"observation_keys", o_.observation_keys}};
  }

 private:
  Options o_;
  std::shared_ptr<BridgeConnection> connection_;  // per worker process (after fork)
};

}  // namespace

void register_env_bridge_evaluator(Registry& registry) {
  registry.add<Evaluator, EnvBridgeEvaluator>(
      "EnvBridgeEvaluator",
      "Closed-loop rollouts in an external benchmark env (gym-aloha, LIBERO, ...) behind the ZeroMQ "
      "environment "
      "bridge (tools/envbridge/): the same episodes, workers, results and report as SimEvaluator.");
}

}  // namespace fluxvla::eval
