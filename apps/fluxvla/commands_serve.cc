// `fluxvla serve ARTIFACT` (a PolicyServer over the artifact's policy, docs/serving.md),
// `fluxvla serve keygen` (CURVE key pairs), `fluxvla serve status ENDPOINT` (get_status /
// get_metadata as JSON), and `fluxvla artifact predict ARTIFACT --observation FILE`'s body (one
// local prediction of a wire-format observation: the reference a served answer is compared with).
// keygen and status need no libtorch; serving and predicting an artifact do.
#include <csignal>
#include <cstdio>
#include <memory>

#include <nlohmann/json.hpp>

#include "commands.h"
#include "fluxvla/core/error.h"
#include "fluxvla/core/logging.h"
#include "fluxvla/io/atomic_file_writer.h"
#include "fluxvla/io/npy.h"
#include "fluxvla/serve/curve.h"
#include "fluxvla/serve/policy_server.h"
#include "fluxvla/serve/protocol.h"
#include "fluxvla/serve/request_client.h"
#include "fluxvla/serve/wire_codec.h"
#ifdef FLUXVLA_WITH_TORCH
#include "fluxvla/core/registry.h"
#include "fluxvla/eval/closed_loop.h"
#include "fluxvla/models/vla.h"
#include "fluxvla/train/artifact.h"
#include "modules.h"
#endif

namespace fluxvla::app {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

void add_keygen_command(CLI::App* serve) {
  struct Args {
    std::string out = "keys", name = "server";
    bool force = false;
  };
  auto a = std::make_shared<Args>();
  auto* keygen = serve->add_subcommand(
      "keygen",
      "Generate a CURVE key pair: OUT/NAME.key (public: give it to the other side) and OUT/NAME.key_secret\n"
      "(private, mode 0600). One pair for the server (--secret-key), one per client (--allow on the "
      "server).");
  keygen->add_option("--out", a->out, "Folder for the key files")->capture_default_str();
  keygen->add_option("--name", a->name, "Key name (server, robot1, ...)")->capture_default_str();
  keygen->add_flag("--force", a->force, "Replace existing key files of that name");
  keygen->callback([a] {
    const serve::CurveKeyPair pair = serve::generate_curve_keypair();
    serve::write_curve_keypair(a->out, a->name, pair, a->force);
    std::printf("wrote %s/%s.key (public %s) and %s/%s.key_secret\n", a->out.c_str(), a->name.c_str(),
                pair.public_key.c_str(), a->out.c_str(), a->name.c_str());
  });
}

void add_status_command(CLI::App* serve) {
  struct Args {
    std::string endpoint, server_key, client_key;
    bool metadata = false;
    int timeout_ms = 2000;
  };
  auto a = std::make_shared<Args>();
  auto* status = serve->add_subcommand(
      "status", "Ask a running server for get_status (or --metadata) and print the JSON.");
  status->add_option("endpoint", a->endpoint, "Server endpoint (tcp://127.0.0.1:5555)")->required();
  status->add_flag("--metadata", a->metadata, "get_metadata instead of get_status");
  status->add_option("--server-key", a->server_key, "The server's public key file (CURVE)");
  status->add_option("--client-key", a->client_key, "This client's secret key file (CURVE)");
  status->add_option("--timeout-ms", a->timeout_ms, "Reply timeout")->capture_default_str();
  status->callback([a] {
    serve::RequestClient client(
        a->endpoint, serve::with_curve_key_files({.timeout_ms = a->timeout_ms, .retries = 1}, a->server_key,
                                                 a->client_key));
    const serve::Endpoint e = a->metadata ? serve::Endpoint::kGetMetadata : serve::Endpoint::kGetStatus;
    const json reply = serve::decode_reply(client.request(serve::encode_request(e, 1, "")),
                                           a->endpoint + " " + serve::to_string(e), 1);
    std::printf("%s\n", reply.dump(2).c_str());
  });
}

#ifdef FLUXVLA_WITH_TORCH
// The artifact's policy for serving / predicting: loaded once; each session gets its own
// ClosedLoopPolicy (observation history) over the shared model.
struct ArtifactPolicy {
  std::shared_ptr<Registry> registry = std::make_shared<Registry>();
  train::Policy policy;
  double fps = 0;
  models::PredictOptions predict;

  ArtifactPolicy(const std::string& artifact, double fps_option, int64_t denoising_steps, int threads) {
    register_all_modules(registry.get());
    models::set_compute_threads(threads);
    policy = train::load_policy(*registry, artifact);
    predict.denoising_steps = denoising_steps;
    fps = fps_option;
    if (fps <= 0) {
      const std::optional<data::lerobot::DatasetInfo> trained = eval::training_dataset_info(policy);
      if (!trained)
        throw ConfigError(fmt::format(
            "{}: the training dataset is no longer readable to learn its fps: give --fps", artifact));
      fps = trained->fps;
    }
  }
  std::unique_ptr<eval::ClosedLoopPolicy> make(double rate) const {
    return std::make_unique<eval::ClosedLoopPolicy>(*registry, policy, rate, predict);
  }
  // get_metadata's fields beyond runtime::PolicyInfo.
  json metadata() const {
    const std::unique_ptr<eval::ClosedLoopPolicy> p = make(fps);
    const auto [w, h] = p->camera_size();
    json sizes = json::object();
    std::vector<std::string> keys;
    for (const std::string& camera : p->info().cameras) {
      sizes[camera] = {w, h};
      keys.push_back("observation.images." + camera);
    }
    if (policy.env.state_dim > 0) keys.push_back("observation.state");
    keys.push_back("task");
    json groups = json::array();
    if (policy.stats)
      for (const std::string& g : policy.stats->groups()) groups.push_back(g);
    return {{"artifact", policy.dir.string()},
            {"model_type", policy.manifest.model_type},
            {"image_sizes", sizes},
            {"observation_keys", keys},
            {"state_dim", policy.env.state_dim},
            {"normalization_keys", groups}};
  }
};

serve::PolicyServer* g_server = nullptr;
extern "C" void stop_serving(int) {
  if (g_server != nullptr) g_server->stop();
}

struct ServeArgs {
  std::string artifact, secret_key, allow;
  serve::PolicyServerOptions o;
  double max_message_mb = 16, fps = 0;
  int64_t denoising_steps = 0;
  int threads = 1;
};

// Loads the artifact and the keys, then serves until Ctrl-C, SIGTERM or an authorized kill.
void run_server(const ServeArgs& a) {
  auto policy = std::make_shared<ArtifactPolicy>(a.artifact, a.fps, a.denoising_steps, a.threads);
  serve::PolicyServerOptions o = a.o;
  o.max_message_bytes = static_cast<int64_t>(a.max_message_mb * (1 << 20));
  if (!a.secret_key.empty()) o.secret_key = serve::read_curve_key(a.secret_key);
  if (!a.allow.empty()) o.allowed_client_keys = serve::read_curve_allow_list(a.allow);
  o.metadata = policy->metadata();
  serve::PolicyServer server([policy] { return policy->make(policy->fps); }, o);
  g_server = &server;
  std::signal(SIGINT, stop_serving);
  std::signal(SIGTERM, stop_serving);
  std::printf("serving %s on %s\n", a.artifact.c_str(), server.endpoint().c_str());
  std::fflush(stdout);
  server.run();
  g_server = nullptr;
  const json s = server.status();
  std::printf("stopped after %.1f s: %llu requests, %llu predictions\n", s["uptime_s"].get<double>(),
              static_cast<unsigned long long>(s["total_requests"].get<uint64_t>()),
              static_cast<unsigned long long>(s["predictions"].get<uint64_t>()));
}

void add_serve_artifact(CLI::App* serve) {
  auto a = std::make_shared<ServeArgs>();
  serve->add_option("artifact", a->artifact, "Artifact folder (runs/<name>/artifact)")
      ->check(CLI::ExistingDirectory);
  serve->add_option("--bind", a->o.bind, "ZeroMQ endpoint to bind (non-loopback needs --secret-key)")
      ->capture_default_str();
  serve->add_option("--secret-key", a->secret_key,
                    "The server's CURVE secret key file (fluxvla serve keygen): encrypts");
  serve->add_option(
      "--allow", a->allow,
      "Client public keys let in: a .key file, a file of keys, or a folder of *.key (needs --secret-key)");
  serve->add_flag(
      "--allow-insecure-bind", a->o.allow_insecure_bind,
      "Bind a non-loopback address WITHOUT encryption or authentication: anyone who can reach the\n"
      "port can run the policy and read its actions");
  serve->add_flag("--allow-kill", a->o.allow_kill, "Honour the kill endpoint from clients on the allow-list");
  serve->add_option("--queue", a->o.queue_capacity, "Requests queued for the model before `overloaded`")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  serve->add_option("--max-message-mb", a->max_message_mb, "Largest request accepted (MiB)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  serve
      ->add_option("--deadline-ms", a->o.default_deadline_ms,
                   "Deadline of requests that name none: older ones are answered deadline_exceeded (0: none)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  serve->add_option("--max-sessions", a->o.max_sessions, "Client sessions (observation histories) kept")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  serve->add_option("--fps", a->fps, "Observation rate (0: the training dataset's)")
      ->check(CLI::NonNegativeNumber);
  serve->add_option("--denoising-steps", a->denoising_steps, "Flow-matching Euler steps (0: the model's)")
      ->check(CLI::NonNegativeNumber);
  serve->add_option("--threads", a->threads, "libtorch compute threads")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  serve->callback([a, serve] {
    if (!serve->get_subcommands().empty()) return;  // keygen / status ran
    if (a->artifact.empty()) throw CLI::RequiredError("artifact");
    run_server(*a);
  });
}

#endif

}  // namespace

void add_serve_command(CLI::App* app) {
  auto* serve = app->add_subcommand(
      "serve",
      "Serve an artifact's policy over ZeroMQ (docs/serving.md): `fluxvla serve ARTIFACT` binds\n"
      "tcp://127.0.0.1:5555 by default and speaks the original FluxVLA msgpack protocol (v1) and v2 (ids,\n"
      "sessions, deadlines, RTC, structured errors); `serve keygen` makes CURVE keys; `serve status` asks\n"
      "a running server. Stop with Ctrl-C.");
  add_keygen_command(serve);
  add_status_command(serve);
#ifdef FLUXVLA_WITH_TORCH
  add_serve_artifact(serve);
#else
  serve->require_subcommand(1);
#endif
}

#ifdef FLUXVLA_WITH_TORCH
void predict_wire_observation(const WireObservationPrediction& p) {
  const ArtifactPolicy artifact(p.artifact, p.fps, p.denoising_steps, /*threads=*/1);
  const std::unique_ptr<eval::ClosedLoopPolicy> policy = artifact.make(artifact.fps);
  const Sample obs = serve::sample_from_wire(
      serve::decode_message(io::read_whole_file(p.observation), p.observation), p.observation);
  runtime::PolicyRequest request;
  request.noise_seed = p.seed;
  const runtime::PolicyOutput out = policy->predict(obs, request);
  if (out.actions.numel() == 0)
    throw Error(fmt::format("{}: the policy gave up on this observation", p.observation));
  io::write_npy(p.out, out.actions);
  if (!p.model_out.empty()) io::write_npy(p.model_out, out.model_actions);
  std::printf("wrote %s: %s\n", p.out.c_str(), out.actions.describe().c_str());
}
#endif

}  // namespace fluxvla::app
