#include "fluxvla/eval/closed_loop_evaluator.h"

#include <algorithm>
#include <chrono>
#include <map>
#include <set>
#include <thread>

#include "fluxvla/core/config_io.h"
#include "fluxvla/core/logging.h"
#include "fluxvla/core/text.h"
#include "fluxvla/data/lerobot/info.h"
#include "fluxvla/eval/mirrored_expert.h"
#include "fluxvla/io/atomic_file_writer.h"
#include "fluxvla/sim/datagen.h"

namespace fluxvla::eval {

namespace fs = std::filesystem;
using ojson = nlohmann::ordered_json;

void ClosedLoopOptions::validate() const {
  if (trials < 1) throw ConfigError(fmt::format("trials: must be >= 1 (got {})", trials));
  if (first_trial < 0) throw ConfigError("first_trial: must be >= 0");
  if (execute_steps < 0) throw ConfigError("execute_steps: must be >= 0 (0: the whole chunk)");
  if (settle_steps < 0) throw ConfigError("settle_steps: must be >= 0");
  if (inference_delay_steps < 0) throw ConfigError("inference_delay_steps: must be >= 0");
  try {
    rtc.validate();
  } catch (const ConfigError& e) {
    throw ConfigError(fmt::format("rtc.{}", e.what()));
  }
  if (horizon < 0) throw ConfigError("horizon: must be >= 0 (0: the task's)");
  if (workers < 1) throw ConfigError(fmt::format("workers: must be >= 1 (got {})", workers));
  if (shard_by != "episode" && shard_by != "task")
    throw ConfigError(fmt::format("shard_by: '{}' is not episode | task", shard_by));
  if (videos < 0) throw ConfigError("videos: must be >= 0");
  if (image_size && (image_size->size() != 2 || (*image_size)[0] < 8 || (*image_size)[1] < 8))
    throw ConfigError("image_size: expected [width, height], each >= 8");
  if (denoising_steps < 0) throw ConfigError("denoising_steps: must be >= 0");
  if (threads < 0) throw ConfigError("threads: must be >= 0");
  if (!embodiment.is_null() &&
      (!embodiment.is_map() || !embodiment.find("env") || !embodiment.find("policy")))
    throw ConfigError("embodiment: expected null or {env: LAYOUT, policy: LAYOUT}");
}

namespace {

ojson rtc_json(const runtime::RtcOptions& r) { return to_json(dump_options(r)); }

std::vector<EpisodeSpec> remaining(const std::vector<EpisodeSpec>& plan,
                                   const std::vector<EpisodeResult>& done) {
  std::set<int64_t> have;
  for (const EpisodeResult& r : done) have.insert(r.index);
  std::vector<EpisodeSpec> out;
  for (const EpisodeSpec& s : plan)
    if (!have.count(s.index)) out.push_back(s);
  return out;
}

std::string crash_message(const EvalContext& ctx, const std::vector<WorkerFailure>& failures) {
  std::string m = "evaluation incomplete:";
  for (const WorkerFailure& f : failures) {
    std::vector<std::string> eps;
    for (const EpisodeSpec& e : f.unfinished) eps.push_back(fmt::format("{}#{}", e.task_name, e.trial));
    m += fmt::format("\n  worker {} {} with {} episode(s) unfinished ({}); log {}", f.worker, f.status,
                     f.unfinished.size(), join(eps), f.log.string());
    if (!f.error.empty()) {
      const size_t nl = f.error.rfind('\n');
      m += "\n    " + f.error.substr(nl == std::string::npos ? 0 : nl + 1);
    }
  }
  m += fmt::format("\nthe finished episodes are in {}; rerun with --resume to complete it",
                   (ctx.out_dir / "episodes.jsonl").string());
  return m;
}

}  // namespace

// An RTC route the policy cannot honour fails here, before any worker starts (the workers
// check it again per episode).
void ClosedLoopEvaluator::check_rtc(const Registry& registry, const EvalContext& ctx) const {
  if (common_.rtc.route == runtime::RtcRoute::kNone) return;
  if (!common_.expert.empty())
    throw ConfigError(
        fmt::format("eval.rtc.route: '{}' needs a chunking policy; eval.expert acts one step at a time",
                    runtime::to_string(common_.rtc.route)));
  const ClosedLoopPolicy p(registry, ctx.load_policy(), tasks_[0].control_hz);
  if (const std::string why = p.info().rtc.refusal(common_.rtc.route); !why.empty())
    throw ConfigError(fmt::format("eval.rtc.route: '{}' cannot be honoured by policy {}: {}",
                                  runtime::to_string(common_.rtc.route), p.info().name, why));
}

ojson ClosedLoopEvaluator::evaluate(const Registry& registry, const EvalContext& ctx) {
  const auto start = std::chrono::steady_clock::now();
  tasks_ = resolve_tasks(registry, ctx);
  for (const TaskRef& t : tasks_) {
    if (t.control_hz != tasks_[0].control_hz) {
      throw ConfigError(
          fmt::format("eval.tasks: '{}' runs at {} Hz but '{}' at {} Hz; evaluate them separately", t.name,
                      t.control_hz, tasks_[0].name, tasks_[0].control_hz));
    }
  }
  check_rtc(registry, ctx);
  const std::vector<EpisodeSpec> plan = make_plan(ctx);
  std::vector<EpisodeResult> done = prepare_output(ctx, plan);
  const std::vector<EpisodeSpec> pending = remaining(plan, done);

  ShardOptions so;
  so.workers = ctx.workers.value_or(common_.workers);
  so.by = common_.shard_by == "task" ? ShardBy::kTask : ShardBy::kEpisode;
  so.progress = ctx.progress;
  so.total = static_cast<int64_t>(plan.size());
  so.finished_before = static_cast<int64_t>(done.size());
  for (const EpisodeResult& r : done) so.successes_before += r.success ? 1 : 0;
  if (!done.empty())
    std::fprintf(stderr, "[eval] resuming: %zu of %zu episodes already recorded\n", done.size(), plan.size());
  ShardOutcome outcome = run_sharded(pending, so, ctx.out_dir, [&](int64_t worker) {
    return make_worker(registry, ctx, worker, so.workers);
  });

  EvalReportInput in;
  in.evaluator = name_;
  in.header = header(ctx);
  in.plan = plan;
  in.results = std::move(done);
  for (EpisodeResult& r : outcome.results) in.results.push_back(std::move(r));
  in.failures = outcome.failures;
  in.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  in.workers = so.workers;
  const ojson summary = write_eval_outputs(ctx.out_dir, in);
  if (!outcome.failures.empty()) throw Error(crash_message(ctx, outcome.failures));
  return summary;
}

std::vector<EpisodeSpec> ClosedLoopEvaluator::make_plan(const EvalContext& ctx) const {
  const int64_t videos = ctx.videos.value_or(common_.videos);
  std::vector<EpisodeSpec> plan;
  for (size_t t = 0; t < tasks_.size(); ++t) {
    for (int64_t k = 0; k < common_.trials; ++k) {
      EpisodeSpec s;
      s.index = static_cast<int64_t>(plan.size());
      s.task = static_cast<int64_t>(t);
      s.task_name = tasks_[t].name;
      s.suite = tasks_[t].suite;
      s.trial = common_.first_trial + k;
      s.seed = sim::kEvalSeedBase + static_cast<uint64_t>(common_.first_trial + k);
      s.video = k < videos;
      plan.push_back(std::move(s));
    }
  }
  return plan;
}

// What fixes the outcomes: --resume refuses to mix episodes of a different evaluation.
ojson ClosedLoopEvaluator::plan_json(const EvalContext& ctx, const std::vector<EpisodeSpec>& plan) const {
  ojson tasks = ojson::array(), episodes = ojson::array();
  for (const TaskRef& t : tasks_) tasks.push_back(t.name);
  for (const EpisodeSpec& e : plan) episodes.push_back({e.index, e.task_name, e.trial, e.seed, e.video});
  ojson artifact;
  try {
    artifact = ojson::parse(io::read_whole_file(ctx.artifact / "manifest.json")).at("files");
  } catch (const std::exception&) {
    artifact = ctx.artifact.string();
  }
  return {{"evaluator", name_},
          {"artifact_files", artifact},
          {"tasks", tasks},
          {"execute_steps", common_.execute_steps},
          {"inference_delay_steps", common_.inference_delay_steps},
          {"asynchronous", common_.asynchronous},
          {"rtc", rtc_json(common_.rtc)},
          {"settle_steps", common_.settle_steps},
          {"noop_action", common_.noop_action},
          {"horizon", common_.horizon},
          {"image_size", common_.image_size ? ojson(*common_.image_size) : ojson()},
          {"denoising_steps", common_.denoising_steps},
          {"embodiment", common_.embodiment.describe()},
          {"video_camera", common_.video_camera},
          {"expert", common_.expert},
          {"environment", describe()},
          {"episodes", episodes}};
}

// Fresh: old results removed. --resume: the recorded episodes of the same plan, consolidated
// into episodes.jsonl (so a second interruption loses nothing either).
std::vector<EpisodeResult> ClosedLoopEvaluator::prepare_output(const EvalContext& ctx,
                                                               const std::vector<EpisodeSpec>& plan) const {
  const fs::path dir = ctx.out_dir;
  const ojson want = plan_json(ctx, plan);
  std::vector<EpisodeResult> done;
  if (ctx.resume && fs::exists(dir / "plan.json")) {
    const ojson had = ojson::parse(io::read_whole_file(dir / "plan.json"));
    for (const auto& [key, value] : want.items()) {
      if (!had.contains(key) || had[key] != value) {
        throw ConfigError(fmt::format(
            "--resume: {} was recorded with a different `{}`; rerun without --resume to start over",
            (dir / "plan.json").string(), key));
      }
    }
    std::map<int64_t, EpisodeResult> by_index;
    std::vector<fs::path> files = {dir / "episodes.jsonl"};
    if (fs::is_directory(dir / "workers"))
      for (const auto& e : fs::directory_iterator(dir / "workers"))
        if (e.path().extension() == ".jsonl") files.push_back(e.path());
    for (const fs::path& f : files)
      for (EpisodeResult& r : read_episode_results(f)) by_index[r.index] = std::move(r);
    std::string lines;
    for (auto& [i, r] : by_index) {
      lines += r.to_json().dump() + "\n";
      done.push_back(std::move(r));
    }
    io::write_file_atomically(dir / "episodes.jsonl", lines);
    fs::remove_all(dir / "workers");
    return done;
  }
  if (ctx.resume) log_warn("--resume: {} has no plan.json; starting a fresh evaluation", dir.string());
  fs::remove(dir / "episodes.jsonl");
  fs::remove_all(dir / "workers");
  fs::remove_all(dir / "videos");
  fs::create_directories(dir);
  io::write_file_atomically(dir / "plan.json", want.dump(1) + "\n");
  return done;
}

// Runs in the worker (after fork): loads the policy, builds the envs lazily per task.
EpisodeFn ClosedLoopEvaluator::make_worker(const Registry& registry, const EvalContext& ctx, int64_t worker,
                                           int64_t workers) {
  const int64_t threads =
      common_.threads > 0
          ? common_.threads
          : std::max<int64_t>(1, static_cast<int64_t>(std::thread::hardware_concurrency()) / workers);
  models::set_compute_threads(static_cast<int>(threads));
  std::shared_ptr<ActionSource> policy;
  std::pair<int, int> size{224, 224};
  RolloutOptions ro;
  ro.execute_steps = common_.execute_steps;
  ro.inference_delay_steps = common_.inference_delay_steps;
  ro.asynchronous = common_.asynchronous;
  ro.rtc = common_.rtc;
  if (!common_.expert.empty()) {
    fs::path file;
    try {
      file = sim::resolve_task_config(common_.expert, sim::shipped_task_dirs(), ctx.config_dir);
    } catch (const ConfigError& e) {
      throw ConfigError(fmt::format("eval.expert: {}", e.what()));
    }
    std::shared_ptr<const sim::Task> task = sim::load_task(registry, file);
    sim::EnvOptions mirror;
    mirror.cameras = std::vector<std::string>{};
    policy = std::make_shared<MirroredExpert>(task, task->make_env(mirror));
    ro.execute_steps = 1;  // the expert plans every step
  } else {
    models::PredictOptions predict;
    predict.denoising_steps = common_.denoising_steps;
    auto p = std::make_shared<ClosedLoopPolicy>(registry, ctx.load_policy(), tasks_[0].control_hz, predict);
    size = common_.image_size ? std::pair{static_cast<int>((*common_.image_size)[0]),
                                          static_cast<int>((*common_.image_size)[1])}
                              : p->camera_size();
    policy = p;
  }
  auto embodiment = std::make_shared<EmbodimentMapping>(build_embodiment());
  auto envs = std::make_shared<std::map<int64_t, std::unique_ptr<EvalEnv>>>();
  ro.settle_steps = common_.settle_steps;
  ro.noop_action = common_.noop_action, ro.horizon = common_.horizon, ro.video_camera = common_.video_camera;
  return [this, policy, embodiment, envs, size, ro, worker, ctx](const EpisodeSpec& spec) {
    auto& env = (*envs)[spec.task];
    if (!env) env = make_env(spec.task, policy->info().cameras, size, worker, ctx);
    const std::string video =
        spec.video ? fmt::format("videos/{}/trial_{:03d}.mp4", spec.task_name, spec.trial) : std::string();
    return run_episode(*env, *policy, *embodiment, spec, ro, ctx.out_dir, video);
  };
}

EmbodimentMapping ClosedLoopEvaluator::build_embodiment() const {
  EmbodimentMapping m;
  if (common_.embodiment.is_null()) return m;
  const EmbodimentLayout env =
      parse_embodiment_layout(*common_.embodiment.find("env"), "eval.embodiment.env");
  const EmbodimentLayout pol =
      parse_embodiment_layout(*common_.embodiment.find("policy"), "eval.embodiment.policy");
  m.state.emplace(env, pol, "eval.embodiment (observation.state: env -> policy)");
  m.action.emplace(pol, env, "eval.embodiment (action: policy -> env)");
  return m;
}

ojson ClosedLoopEvaluator::header(const EvalContext& ctx) const {
  ojson sources = ojson::array();
  for (const TaskRef& t : tasks_) sources.push_back(t.source);
  std::string checkpoint;
  try {
    checkpoint =
        ojson::parse(io::read_whole_file(ctx.artifact / "manifest.json"))["info"].value("checkpoint", "");
  } catch (const std::exception&) {
  }
  return {{"artifact", common_.expert.empty() ? ctx.artifact.string() : ""},
          {"policy",
           common_.expert.empty() ? "artifact" : "scripted expert of " + common_.expert + " (mirrored)"},
          {"checkpoint", checkpoint},
          {"task_sources", sources},
          {"environment", describe()},
          {"trials_per_task", common_.trials},
          {"first_seed", sim::kEvalSeedBase + static_cast<uint64_t>(common_.first_trial)},
          {"execute_steps", common_.execute_steps},
          {"inference_delay_steps", common_.inference_delay_steps},
          {"asynchronous", common_.asynchronous},
          {"rtc", rtc_json(common_.rtc)},
          {"settle_steps", common_.settle_steps},
          {"horizon", common_.horizon},
          {"shard_by", common_.shard_by}};
}

}  // namespace fluxvla::eval
