// `fluxvla infer CONFIG --artifact A`: a deployment run (runtime/runner.h) of an exported
// artifact against the real-time simulated robot (sim/sim_operator.h), with the `runtime`,
// `operator` and optional `inference.postprocess` sections of CONFIG. Writes profile.json (per
// stage latency percentiles, schedule counters, episodes), trajectory.json (every tick's raw and
// sent command) and trajectory.svg into --out.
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
#include "fluxvla/eval/closed_loop.h"
#include "fluxvla/io/atomic_file_writer.h"
#include "fluxvla/models/vla.h"
#include "fluxvla/runtime/postprocess/post_processor.h"
#include "fluxvla/runtime/runner.h"
#include "fluxvla/sim/datagen.h"
#include "fluxvla/sim/sim_operator.h"
#include "fluxvla/train/artifact.h"
#include "modules.h"
#include "svg_plot.h"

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

}  // namespace

void add_infer_command(CLI::App* app) {
  struct InferArgs {
    std::string config, artifact, out;
    std::vector<std::string> overrides;
    double duration = -1;
    int64_t episodes = -1;
    bool synchronous = false;
  };
  auto a = std::make_shared<InferArgs>();
  auto* infer = app->add_subcommand(
      "infer",
      "Deploy an artifact against the real-time simulated robot (docs/runtime.md): four stages per chunk\n"
      "(preprocess -> predict -> postprocess -> execute) on a wall clock, synchronous or asynchronous, with\n"
      "RTC and trajectory post-processing from CONFIG's `runtime`, `operator` and `inference.postprocess`\n"
      "sections. Writes profile.json (p50 / p99 per stage), trajectory.json and trajectory.svg to --out.");
  infer->add_option("config", a->config, "Deployment config (configs/runtime/*.yaml)")
      ->required()
      ->check(CLI::ExistingFile);
  infer->add_option("--artifact", a->artifact, "Artifact folder (runs/<name>/artifact)")
      ->required()
      ->check(CLI::ExistingDirectory);
  infer->add_option("--set", a->overrides, "Override a value of CONFIG: path=value (repeatable).")
      ->take_all();
  infer->add_option("--out", a->out, "Output folder (default: <artifact>/../infer).");
  infer->add_option("--duration", a->duration, "Seconds to run (overrides runtime.duration_s; 0: episodes).")
      ->check(CLI::NonNegativeNumber);
  infer->add_option("--episodes", a->episodes, "Stop after N episodes (overrides runtime.episodes).")
      ->check(CLI::NonNegativeNumber);
  infer->add_flag("--sync", a->synchronous, "Synchronous execution (runtime.asynchronous: false).");
  infer->callback([a] {
    Registry registry;
    register_all_modules(&registry);
    ConfigLoadOptions lo;
    lo.overrides = a->overrides;
    const ConfigValue root = load_config(a->config, lo);
    const ParseContext ctx{&registry};
    const ConfigValue* rt = root.find("runtime");
    runtime::RunnerOptions ro =
        parse_options<runtime::RunnerOptions>(rt ? *rt : ConfigValue(), "runtime", ctx);
    if (a->duration >= 0) ro.duration_s = a->duration;
    if (a->episodes >= 0) ro.episodes = a->episodes;
    if (a->synchronous) ro.asynchronous = false;
    const ConfigValue* op_cfg = root.find("operator");
    if (op_cfg == nullptr)
      throw ConfigError(fmt::format("{}: no `operator` section (operator.task is required)", a->config));
    const OperatorSection op = parse_options<OperatorSection>(*op_cfg, "operator", ctx);

    fs::path task_file;
    try {
      task_file =
          sim::resolve_task_config(op.task, sim::shipped_task_dirs(), fs::path(a->config).parent_path());
    } catch (const ConfigError& e) {
      throw ConfigError(fmt::format("operator.task: {}", e.what()));
    }
    std::shared_ptr<const sim::Task> task = sim::load_task(registry, task_file);
    models::set_compute_threads(1);
    models::PredictOptions predict;
    predict.denoising_steps = op.denoising_steps;
    eval::ClosedLoopPolicy policy(registry, train::load_policy(registry, a->artifact),
                                  task->info().control_hz, predict);
    sim::EnvOptions eo;
    const std::pair<int, int> size = op.image_size ? std::pair{static_cast<int>((*op.image_size)[0]),
                                                               static_cast<int>((*op.image_size)[1])}
                                                   : policy.camera_size();
    eo.image_width = size.first, eo.image_height = size.second;
    eo.cameras = sim::resolve_cameras(task->info(), policy.info().cameras);
    sim::SimOperator robot(task, eo, op.sim);

    std::unique_ptr<postprocess::PostProcessor> post;
    if (const ConfigValue* inf = root.find("inference");
        inf && inf->find("postprocess") && !inf->find("postprocess")->is_null()) {
      post = registry.build<postprocess::PostProcessor>(
          *inf->find("postprocess"), "inference.postprocess",
          postprocess::TrajectoryLayout{policy.info().action_horizon, policy.info().action_dim});
    }
    runtime::DeploymentRunner runner(policy, robot, std::move(post), ro);
    log_info(
        "infer: {} on {} ({}, {} Hz, execute_steps {}, rtc {}), {}", a->artifact, robot.info().name,
        ro.asynchronous ? "asynchronous" : "synchronous", robot.info().control_hz, ro.execute_steps,
        runtime::to_string(ro.rtc.route),
        ro.duration_s > 0 ? fmt::format("{} s", ro.duration_s) : fmt::format("{} episodes", ro.episodes));
    const runtime::RunnerReport report = runner.run();

    const fs::path out = !a->out.empty() ? fs::path(a->out) : fs::path(a->artifact).parent_path() / "infer";
    fs::create_directories(out);
    ojson profile = report.to_json(/*with_trajectory=*/true);
    const ojson trajectory = std::move(profile["trajectory"]);
    profile.erase("trajectory");
    profile["artifact"] = a->artifact;
    profile["config"] = a->config;
    profile["operator"] = robot.info().name;
    profile["applied_commands"] = robot.applied_commands();
    profile["held_steps"] = robot.held_steps();
    int64_t successes = 0;
    for (const runtime::EpisodeOutcome& e : report.episodes) successes += e.success ? 1 : 0;
    profile["successes"] = successes;
    io::write_file_atomically(out / "profile.json", profile.dump(2) + "\n");
    io::write_file_atomically(out / "trajectory.json", trajectory.dump() + "\n");
    io::write_file_atomically(
        out / "trajectory.svg",
        trajectory_svg(report, profile["stages"], policy.info().action_dim,
                       fmt::format("{} on {}", fs::path(a->artifact).parent_path().filename().string(),
                                   robot.info().name)));
    const ojson& st = profile["stages"];
    std::printf(
        "stop: %s after %.1f s; %lld ticks, %lld chunks, %lld stale rows dropped, %lld holds, %lld stale "
        "commands "
        "executed\n"
        "episodes: %zu (%lld successes)\n"
        "latency p50 / p99 ms: preprocess %.2f / %.2f, predict %.2f / %.2f, postprocess %.3f / %.3f, execute "
        "%.3f / "
        "%.3f, delay %.1f / %.1f, tick jitter %.3f / %.3f\n"
        "wrote %s\n",
        report.stop_reason.c_str(), report.wall_s, static_cast<long long>(report.ticks),
        static_cast<long long>(report.schedule.chunks), static_cast<long long>(report.schedule.stale_rows),
        static_cast<long long>(report.holds), static_cast<long long>(report.stale_commands_executed),
        report.episodes.size(), static_cast<long long>(successes), st["preprocess"]["p50_ms"].get<double>(),
        st["preprocess"]["p99_ms"].get<double>(), st["predict"]["p50_ms"].get<double>(),
        st["predict"]["p99_ms"].get<double>(), st["postprocess"]["p50_ms"].get<double>(),
        st["postprocess"]["p99_ms"].get<double>(), st["execute"]["p50_ms"].get<double>(),
        st["execute"]["p99_ms"].get<double>(), st["delay"]["p50_ms"].get<double>(),
        st["delay"]["p99_ms"].get<double>(), st["tick_jitter"]["p50_ms"].get<double>(),
        st["tick_jitter"]["p99_ms"].get<double>(), (out / "profile.json").c_str());
  });
}

}  // namespace fluxvla::app
