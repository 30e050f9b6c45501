// `fluxvla infer CONFIG --artifact A | --remote ENDPOINT`: a deployment run (runtime/runner.h) of an
// exported artifact, or of a policy server through RemotePolicy (docs/serving.md), against the
// real-time simulated robot (sim/sim_operator.h), with the `runtime`, `operator` and optional
// `inference.postprocess` sections of CONFIG. Writes profile.json (per stage latency percentiles, schedule
// counters, episodes), trajectory.json (every tick's raw and sent command) and trajectory.svg into --out.
#include <cstdio>
#include <memory>
#include <optional>

#include <nlohmann/json.hpp>

#include "commands.h"
#include "fluxvla/core/config_loader.h"
#include "fluxvla/core/error.h"
#include "fluxvla/core/logging.h"
#include "fluxvla/core/options.h"
#include "fluxvla/core/registry.h"
#include "fluxvla/io/atomic_file_writer.h"
#include "fluxvla/runtime/postprocess/post_processor.h"
#include "fluxvla/runtime/runner.h"
#include "fluxvla/serve/remote_policy.h"
#include "fluxvla/sim/datagen.h"
#include "fluxvla/sim/sim_operator.h"
#include "modules.h"
#include "svg_plot.h"
#ifdef FLUXVLA_WITH_TORCH
#include "fluxvla/eval/closed_loop.h"
#include "fluxvla/models/vla.h"
#include "fluxvla/train/artifact.h"
#endif

namespace fluxvla::app {
namespace {

namespace fs = std::filesystem;
using ojson = nlohmann::ordered_json;

// The `operator` section: which robot the deployment drives. Only the simulator exists today.
struct OperatorSection {
  std::string type = "SimOperator";
  std::string task;
  std::optional<std::vector<int64_t>> image_size;
  sim::SimOperatorOptions sim;
  int64_t denoising_steps = 0;

  template <class V>
  void visit(V& v) {
    v.field("type", &type, "SimOperator (the built-in simulator in wall-clock time).");
    v.required("task", &task, "Built-in task name (configs/sim/tasks/) or task config file.");
    v.field("image_size", &image_size,
            "[width, height] cameras render at (null: the training dataset's, else the model's input size).");
    v.field("sim", &sim, "SimOperator latencies, jitter, dropout and sync tolerances.");
    v.field("denoising_steps", &denoising_steps, "Flow-matching Euler steps (0: the model's).");
  }
  void validate() const {
    if (type != "SimOperator") throw ConfigError(fmt::format("type: '{}' is not SimOperator", type));
    if (image_size && (image_size->size() != 2 || (*image_size)[0] < 8 || (*image_size)[1] < 8))
      throw ConfigError("image_size: expected [width, height], each >= 8");
    if (denoising_steps < 0) throw ConfigError("denoising_steps: must be >= 0");
  }
};

// `stages`: the report's stage summaries (RunnerReport::to_json()["stages"]).
std::string trajectory_svg(const runtime::RunnerReport& r, const ojson& s, int64_t dims,
                           const std::string& title) {
  std::vector<std::string> titles;
  std::vector<std::vector<Series>> panels;
  std::vector<double> limits;
  const int64_t shown = std::min<int64_t>(dims, 4);
  for (int64_t d = 0; d < shown; ++d) {
    Series raw{.color = "#9aa5b1", .dash = "4 3", .width = 1.4, .label = "policy (raw)"};
    Series sent{.color = "#1f77b4", .label = "sent"};
    Series held{.color = "#d62728", .width = 2.0, .label = "hold"};
    for (const runtime::TickRecord& t : r.trajectory) {
      if (t.row < 0) {
        held.t.push_back(t.t), held.y.push_back(0.0);
        raw.t.push_back(t.t), raw.y.push_back(std::nan(""));
        sent.t.push_back(t.t), sent.y.push_back(std::nan(""));
        continue;
      }
      raw.t.push_back(t.t), raw.y.push_back(t.raw[static_cast<size_t>(d)]);
      sent.t.push_back(t.t), sent.y.push_back(t.command[static_cast<size_t>(d)]);
    }
    titles.push_back(fmt::format("action[{}]", d));
    panels.push_back({raw, sent, held});
    limits.push_back(0);
  }
  return svg_plot(
      title, titles, panels, limits, std::nan(""),
      fmt::format("{} chunks, {} stale rows dropped, {} holds; delay p50 {:.1f} ms p99 {:.1f} ms; "
                  "tick jitter p99 {:.3f} ms",
                  r.schedule.chunks, r.schedule.stale_rows, r.holds, s["delay"]["p50_ms"].get<double>(),
                  s["delay"]["p99_ms"].get<double>(), s["tick_jitter"]["p99_ms"].get<double>()));
}

struct InferArgs {
  std::string config, artifact, out;
  std::vector<std::string> overrides;
  double duration = -1;
  int64_t episodes = -1;
  bool synchronous = false;
  // --remote: a PolicyServer instead of a local artifact
  std::string remote, server_key, client_key;
  bool raw_images = false;
  int timeout_ms = 5000;
};

// The config's sections, parsed and validated.
struct InferSetup {
  ConfigValue root;
  runtime::RunnerOptions runner;
  OperatorSection op;
  std::shared_ptr<const sim::Task> task;
};

InferSetup load_setup(const Registry& registry, const InferArgs& a) {
  ConfigLoadOptions lo;
  lo.overrides = a.overrides;
  InferSetup s;
  s.root = load_config(a.config, lo);
  const ParseContext ctx{&registry};
  const ConfigValue* rt = s.root.find("runtime");
  s.runner = parse_options<runtime::RunnerOptions>(rt ? *rt : ConfigValue(), "runtime", ctx);
  if (a.duration >= 0) s.runner.duration_s = a.duration;
  if (a.episodes >= 0) s.runner.episodes = a.episodes;
  if (a.synchronous) s.runner.asynchronous = false;
  const ConfigValue* op_cfg = s.root.find("operator");
  if (op_cfg == nullptr)
    throw ConfigError(fmt::format("{}: no `operator` section (operator.task is required)", a.config));
  s.op = parse_options<OperatorSection>(*op_cfg, "operator", ctx);
  fs::path task_file;
  try {
    task_file =
        sim::resolve_task_config(s.op.task, sim::shipped_task_dirs(), fs::path(a.config).parent_path());
  } catch (const ConfigError& e) {
    throw ConfigError(fmt::format("operator.task: {}", e.what()));
  }
  s.task = sim::load_task(registry, task_file);
  return s;
}

// The policy the deployment runs and the camera size it wants.
struct InferPolicy {
  std::unique_ptr<runtime::Policy> policy;
  std::pair<int, int> camera_size;
  serve::RemotePolicy* remote = nullptr;  // set for --remote (its request profile goes to profile.json)
};

InferPolicy make_policy(const Registry& registry, const InferArgs& a, const InferSetup& s) {
  InferPolicy p;
  if (!a.remote.empty()) {
    serve::RemotePolicyOptions ro;
    ro.endpoint = a.remote;
    ro.jpeg_images = !a.raw_images;
    ro.client =
        serve::with_curve_key_files({.timeout_ms = a.timeout_ms, .retries = 3}, a.server_key, a.client_key);
    auto remote = std::make_unique<serve::RemotePolicy>(ro);
    p.camera_size =
        remote->info().cameras.empty() ? std::pair{224, 224} : remote->camera_size(remote->info().cameras[0]);
    p.remote = remote.get();
    p.policy = std::move(remote);
    return p;
  }
#ifdef FLUXVLA_WITH_TORCH
  models::set_compute_threads(1);
  models::PredictOptions predict;
  predict.denoising_steps = s.op.denoising_steps;
  auto local = std::make_unique<eval::ClosedLoopPolicy>(registry, train::load_policy(registry, a.artifact),
                                                        s.task->info().control_hz, predict);
  p.camera_size = local->camera_size();
  p.policy = std::move(local);
  return p;
#else
  (void)registry;
  (void)s;
  throw ConfigError(
      "this fluxvla is built without libtorch (robot side): deploy through a server with --remote");
#endif
}

void write_outputs(const InferArgs& a, const runtime::RunnerReport& report, const sim::SimOperator& robot,
                   const InferPolicy& p) {
  const fs::path out = !a.out.empty()        ? fs::path(a.out)
                       : !a.artifact.empty() ? fs::path(a.artifact).parent_path() / "infer"
                                             : fs::path("runs/infer_remote");
  fs::create_directories(out);
  ojson profile = report.to_json(/*with_trajectory=*/true);
  const ojson trajectory = std::move(profile["trajectory"]);
  profile.erase("trajectory");
  profile["artifact"] = a.artifact;
  profile["config"] = a.config;
  profile["operator"] = robot.info().name;
  profile["policy"] = p.policy->info().name;
  if (p.remote != nullptr) profile["remote"] = ojson::parse(p.remote->profile_summary().dump());
  profile["applied_commands"] = robot.applied_commands();
  profile["held_steps"] = robot.held_steps();
  int64_t successes = 0;
  for (const runtime::EpisodeOutcome& e : report.episodes) successes += e.success ? 1 : 0;
  profile["successes"] = successes;
  io::write_file_atomically(out / "profile.json", profile.dump(2) + "\n");
  io::write_file_atomically(out / "trajectory.json", trajectory.dump() + "\n");
  const std::string name =
      !a.artifact.empty() ? fs::path(a.artifact).parent_path().filename().string() : a.remote;
  io::write_file_atomically(out / "trajectory.svg",
                            trajectory_svg(report, profile["stages"], p.policy->info().action_dim,
                                           fmt::format("{} on {}", name, robot.info().name)));
  const ojson& st = profile["stages"];
  const auto ms = [&](const char* stage, const char* q) { return st[stage][q].get<double>(); };
  std::printf(
      "stop: %s after %.1f s; %lld ticks, %lld chunks, %lld stale rows dropped, %lld holds, %lld stale "
      "commands "
      "executed\n"
      "episodes: %zu (%lld successes)\n"
      "latency p50 / p99 ms: preprocess %.2f / %.2f, predict %.2f / %.2f, transport %.2f / %.2f, postprocess "
      "%.3f / "
      "%.3f, execute %.3f / %.3f, delay %.1f / %.1f, tick jitter %.3f / %.3f\n"
      "wrote %s\n",
      report.stop_reason.c_str(), report.wall_s, static_cast<long long>(report.ticks),
      static_cast<long long>(report.schedule.chunks), static_cast<long long>(report.schedule.stale_rows),
      static_cast<long long>(report.holds), static_cast<long long>(report.stale_commands_executed),
      report.episodes.size(), static_cast<long long>(successes), ms("preprocess", "p50_ms"),
      ms("preprocess", "p99_ms"), ms("predict", "p50_ms"), ms("predict", "p99_ms"), ms("transport", "p50_ms"),
      ms("transport", "p99_ms"), ms("postprocess", "p50_ms"), ms("postprocess", "p99_ms"),
      ms("execute", "p50_ms"), ms("execute", "p99_ms"), ms("delay", "p50_ms"), ms("delay", "p99_ms"),
      ms("tick_jitter", "p50_ms"), ms("tick_jitter", "p99_ms"), (out / "profile.json").c_str());
}

void run_infer(const InferArgs& a) {
  if (a.artifact.empty() == a.remote.empty())
    throw ConfigError(
        "infer: give exactly one of --artifact (a local policy) and --remote (a policy server)");
  Registry registry;
  register_all_modules(&registry);
  const InferSetup s = load_setup(registry, a);
  const InferPolicy p = make_policy(registry, a, s);
  sim::EnvOptions eo;
  const std::pair<int, int> size = s.op.image_size ? std::pair{static_cast<int>((*s.op.image_size)[0]),
                                                               static_cast<int>((*s.op.image_size)[1])}
                                                   : p.camera_size;
  eo.image_width = size.first, eo.image_height = size.second;
  eo.cameras = sim::resolve_cameras(s.task->info(), p.policy->info().cameras);
  sim::SimOperator robot(s.task, eo, s.op.sim);

  std::unique_ptr<postprocess::PostProcessor> post;
  if (const ConfigValue* inf = s.root.find("inference");
      inf && inf->find("postprocess") && !inf->find("postprocess")->is_null()) {
    post = registry.build<postprocess::PostProcessor>(
        *inf->find("postprocess"), "inference.postprocess",
        postprocess::TrajectoryLayout{p.policy->info().action_horizon, p.policy->info().action_dim});
  }
  const runtime::RunnerOptions& ro = s.runner;
  runtime::DeploymentRunner runner(*p.policy, robot, std::move(post), ro);
  log_info("infer: {} on {} ({}, {} Hz, execute_steps {}, rtc {}), {}", p.policy->info().name,
           robot.info().name, ro.asynchronous ? "asynchronous" : "synchronous", robot.info().control_hz,
           ro.execute_steps, runtime::to_string(ro.rtc.route),
           ro.duration_s > 0 ? fmt::format("{} s", ro.duration_s) : fmt::format("{} episodes", ro.episodes));
  const runtime::RunnerReport report = runner.run();
  write_outputs(a, report, robot, p);
}

}  // namespace

void add_infer_command(CLI::App* app) {
  auto a = std::make_shared<InferArgs>();
  auto* infer = app->add_subcommand(
      "infer",
      "Deploy a policy against the real-time simulated robot (docs/runtime.md): four stages per chunk\n"
      "(preprocess -> predict -> postprocess -> execute) on a wall clock, synchronous or asynchronous, with\n"
      "RTC and trajectory post-processing from CONFIG's `runtime`, `operator` and `inference.postprocess`\n"
      "sections. The policy is a local artifact (--artifact) or a policy server (--remote, "
      "docs/serving.md).\n"
      "Writes profile.json (p50 / p99 per stage), trajectory.json and trajectory.svg to --out.");
  infer->add_option("config", a->config, "Deployment config (configs/runtime/*.yaml)")
      ->required()
      ->check(CLI::ExistingFile);
  infer->add_option("--artifact", a->artifact, "Artifact folder (runs/<name>/artifact)")
      ->check(CLI::ExistingDirectory);
  infer->add_option("--remote", a->remote,
                    "Policy server endpoint (fluxvla serve), e.g. tcp://127.0.0.1:5555");
  infer->add_option("--server-key", a->server_key, "--remote with CURVE: the server's public key file");
  infer->add_option("--client-key", a->client_key, "--remote with CURVE: this client's secret key file");
  infer->add_flag("--raw-images", a->raw_images,
                  "--remote: send camera frames as lossless npy instead of JPEG");
  infer->add_option("--timeout-ms", a->timeout_ms, "--remote: reply timeout per try (3 tries)")
      ->capture_default_str();
  infer->add_option("--set", a->overrides, "Override a value of CONFIG: path=value (repeatable).")
      ->take_all();
  infer->add_option("--out", a->out, "Output folder (default: <artifact>/../infer, or runs/infer_remote).");
  infer->add_option("--duration", a->duration, "Seconds to run (overrides runtime.duration_s; 0: episodes).")
      ->check(CLI::NonNegativeNumber);
  infer->add_option("--episodes", a->episodes, "Stop after N episodes (overrides runtime.episodes).")
      ->check(CLI::NonNegativeNumber);
  infer->add_flag("--sync", a->synchronous, "Synchronous execution (runtime.asynchronous: false).");
  infer->callback([a] { run_infer(*a); });
}

}  // namespace fluxvla::app
