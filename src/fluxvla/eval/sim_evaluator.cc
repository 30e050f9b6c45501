// SimEvaluator: closed-loop evaluation of an artifact in the built-in simulation suites.
// Phases: resolve the tasks -> plan (task x trial, evaluation seeds) -> prepare the output folder
// (fresh or --resume) -> run the shards -> write the outputs.
#include <algorithm>
#include <chrono>
#include <fstream>
#include <map>
#include <set>
#include <thread>

#include <fmt/format.h>

#include "fluxvla/core/config_loader.h"
#include "fluxvla/core/error.h"
#include "fluxvla/core/logging.h"
#include "fluxvla/core/text.h"
#include "fluxvla/eval/closed_loop.h"
#include "fluxvla/eval/evaluator.h"
#include "fluxvla/eval/sharded_evaluation.h"
#include "fluxvla/io/atomic_file_writer.h"
#include "fluxvla/sim/datagen.h"

namespace fluxvla::eval {

void register_offline_evaluators(Registry& registry);

namespace {

namespace fs = std::filesystem;
using ojson = nlohmann::ordered_json;

struct SimEvaluatorOptions {
  std::vector<std::string> tasks;
  std::string suite;
  std::string task_dir = "configs/sim/tasks";
  int64_t trials = 10;
  int64_t first_trial = 0;
  int64_t execute_steps = 0;
  int64_t settle_steps = 0;
  std::vector<double> noop_action;
  int64_t horizon = 0;
  int64_t workers = 1;
  std::string shard_by = "episode";
  int64_t videos = 0;
  std::string video_camera;
  std::optional<std::vector<int64_t>> image_size;
  int64_t denoising_steps = 0;
  int64_t threads = 0;
  ConfigValue embodiment;

  template <class V>
  void visit(V& v) {
    v.field("tasks", &tasks,
            "Tasks to evaluate: names (looked up as <task_dir>/<name>.yaml) or task config files (relative "
            "to the "
            "eval config's folder, then the working directory).");
    v.field("suite", &suite, "Evaluate every task of this suite in task_dir (with or instead of `tasks`).");
    v.field("task_dir", &task_dir, "Folder of the built-in task configs (names and suites resolve here).");
    v.field("trials", &trials,
            "Episodes per task; trial i starts from evaluation state seed 1000000 + first_trial + i.");
    v.field("first_trial", &first_trial, "First evaluation state (configs/sim/eval_states/ pins them).");
    v.field("execute_steps", &execute_steps,
            "K: actions executed from each predicted chunk of H (1 <= K <= H; 0: all H).");
    v.field("settle_steps", &settle_steps,
            "No-op steps after reset before the policy acts (not counted in the horizon).");
    v.field("noop_action", &noop_action, "The settle action (empty: zeros).");
    v.field("horizon", &horizon, "Control steps before an episode fails (0: the task's horizon).");
    v.field("workers", &workers, "Worker processes (results are identical for any number).");
    v.field("shard_by", &shard_by, "How episodes go to workers: episode (index mod N) | task (task mod N).");
    v.field("videos", &videos,
            "Rollout videos recorded per task (the first N trials; mp4 in videos/<task>/).");
    v.field("video_camera", &video_camera, "Camera of the videos (\"\": each task's first camera).");
    v.field(
        "image_size", &image_size,
        "[width, height] the cameras render at (null: the training dataset's, else the model's input size).");
    v.field("denoising_steps", &denoising_steps,
            "Flow-matching Euler steps (0: the model's configured number).");
    v.field("threads", &threads, "Compute threads per worker (0: hardware threads / workers, at least 1).");
    v.field("embodiment", &embodiment,
            "null, or {env: LAYOUT, policy: LAYOUT}: reorder observation.state (env -> policy) and actions "
            "(policy -> env) by part name. LAYOUT: a convention (gr1, aloha, panda_eef; 'gr1:alphabetical' "
            "sorts its parts by name) or [{part: dim}, ...].");
  }
  void validate() const {
    if (tasks.empty() && suite.empty()) throw ConfigError("tasks: name at least one task, or set `suite`");
    if (trials < 1) throw ConfigError(fmt::format("trials: must be >= 1 (got {})", trials));
    if (first_trial < 0) throw ConfigError("first_trial: must be >= 0");
    if (execute_steps < 0) throw ConfigError("execute_steps: must be >= 0 (0: the whole chunk)");
    if (settle_steps < 0) throw ConfigError("settle_steps: must be >= 0");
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
};

struct ResolvedTask {
  fs::path path;
  std::unique_ptr<sim::Task> task;
};

bool looks_like_path(const std::string& s) {
  return s.find('/') != std::string::npos || s.ends_with(".yaml") || s.ends_with(".yml");
}

fs::path resolve_file(const std::string& p, const fs::path& config_dir) {
  const fs::path path(p);
  if (path.is_absolute()) return path;
  if (!config_dir.empty() && fs::exists(config_dir / path)) return config_dir / path;
  return path;
}

// The suite of a task config without building the scene.
std::string suite_of(const fs::path& file) {
  const ConfigValue root = load_config(file.string());
  const ConfigValue* t = root.find("task") ? root.find("task") : &root;
  const ConfigValue* s = t->is_map() ? t->find("suite") : nullptr;
  return s && s->is_string() ? s->as_string() : "";
}

// Camera frame size of the training dataset (meta/info.json of data.dataset.root), if readable.
std::optional<std::pair<int, int>> training_image_size(const train::Policy& policy) {
  const ConfigValue* data = policy.config.find("data");
  const ConfigValue* ds = data ? data->find("dataset") : nullptr;
  const ConfigValue* root = ds ? ds->find("root") : nullptr;
  if (!root || !root->is_string() || policy.env.cameras.empty()) return std::nullopt;
  std::ifstream in(fs::path(root->as_string()) / "meta" / "info.json");
  if (!in) return std::nullopt;
  try {
    const nlohmann::json info = nlohmann::json::parse(in);
    const auto& shape = info.at("features").at(policy.env.cameras.front()).at("shape");
    return std::pair{shape.at(1).get<int>(), shape.at(0).get<int>()};  // [H, W, 3]
  } catch (const nlohmann::json::exception&) {
    return std::nullopt;
  }
}

class SimEvaluator final : public Evaluator {
 public:
  using Options = SimEvaluatorOptions;
  explicit SimEvaluator(Options o) : o_(std::move(o)) {}

  ojson evaluate(const Registry& registry, const EvalContext& ctx) override {
    const auto start = std::chrono::steady_clock::now();
    resolve_tasks(registry, ctx);
    const std::vector<EpisodeSpec> plan = make_plan(ctx);
    std::vector<EpisodeResult> done = prepare_output(ctx, plan);
    const std::vector<EpisodeSpec> todo = remaining(plan, done);

    ShardOptions so;
    so.workers = ctx.workers.value_or(o_.workers);
    so.by = o_.shard_by == "task" ? ShardBy::kTask : ShardBy::kEpisode;
    so.progress = ctx.progress;
    so.total = static_cast<int64_t>(plan.size());
    so.finished_before = static_cast<int64_t>(done.size());
    for (const EpisodeResult& r : done) so.successes_before += r.success ? 1 : 0;
    if (!done.empty())
      std::fprintf(stderr, "[eval] resuming: %zu of %zu episodes already recorded\n", done.size(),
                   plan.size());
    ShardOutcome outcome =
        run_sharded(todo, so, ctx.out_dir, [&](int64_t) { return make_worker(registry, ctx, so); });

    EvalReportInput in;
    in.evaluator = "SimEvaluator";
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

 private:
  void resolve_tasks(const Registry& registry, const EvalContext& ctx) {
    std::vector<fs::path> files;
    for (const std::string& t : o_.tasks) {
      fs::path f =
          looks_like_path(t) ? resolve_file(t, ctx.config_dir) : fs::path(o_.task_dir) / (t + ".yaml");
      if (!fs::exists(f)) {
        std::vector<std::string> known;
        if (fs::is_directory(o_.task_dir))
          for (const auto& e : fs::directory_iterator(o_.task_dir)) known.push_back(e.path().stem().string());
        throw ConfigError(fmt::format("eval.tasks: no task config '{}' ({} does not exist){}", t, f.string(),
                                      did_you_mean(t, known)));
      }
      files.push_back(f);
    }
    if (!o_.suite.empty()) {
      if (!fs::is_directory(o_.task_dir))
        throw ConfigError(fmt::format("eval.task_dir: '{}' is not a folder (needed for suite '{}')",
                                      o_.task_dir, o_.suite));
      std::vector<fs::path> in_suite;
      std::set<std::string> suites;
      for (const auto& e : fs::directory_iterator(o_.task_dir)) {
        if (e.path().extension() != ".yaml") continue;
        const std::string s = suite_of(e.path());
        suites.insert(s);
        if (s == o_.suite) in_suite.push_back(e.path());
      }
      if (in_suite.empty()) {
        throw ConfigError(fmt::format("eval.suite: no task of suite '{}' in {} (suites there: {})", o_.suite,
                                      o_.task_dir,
                                      join(std::vector<std::string>(suites.begin(), suites.end()))));
      }
      std::sort(in_suite.begin(), in_suite.end());
      files.insert(files.end(), in_suite.begin(), in_suite.end());
    }
    std::set<std::string> names;
    for (const fs::path& f : files) {
      ResolvedTask r{f, sim::load_task(registry, f)};
      if (!names.insert(r.task->info().name).second) continue;  // listed and in the suite
      if (!tasks_.empty() && r.task->info().control_hz != tasks_[0].task->info().control_hz) {
        throw ConfigError(fmt::format(
            "eval.tasks: '{}' runs at {} Hz but '{}' at {} Hz; evaluate them separately", r.task->info().name,
            r.task->info().control_hz, tasks_[0].task->info().name, tasks_[0].task->info().control_hz));
      }
      tasks_.push_back(std::move(r));
    }
  }

  std::vector<EpisodeSpec> make_plan(const EvalContext& ctx) const {
    const int64_t videos = ctx.videos.value_or(o_.videos);
    std::vector<EpisodeSpec> plan;
    for (size_t t = 0; t < tasks_.size(); ++t) {
      for (int64_t k = 0; k < o_.trials; ++k) {
        EpisodeSpec s;
        s.index = static_cast<int64_t>(plan.size());
        s.task = static_cast<int64_t>(t);
        s.task_name = tasks_[t].task->info().name;
        s.suite = tasks_[t].task->info().suite;
        s.trial = o_.first_trial + k;
        s.seed = sim::kEvalSeedBase + static_cast<uint64_t>(o_.first_trial + k);
        s.video = k < videos;
        plan.push_back(std::move(s));
      }
    }
    return plan;
  }

  // What fixes the outcomes: --resume refuses to mix episodes of a different evaluation.
  ojson plan_json(const EvalContext& ctx, const std::vector<EpisodeSpec>& plan) const {
    ojson tasks = ojson::array(), episodes = ojson::array();
    for (const ResolvedTask& t : tasks_) tasks.push_back(t.task->info().name);
    for (const EpisodeSpec& e : plan) episodes.push_back({e.index, e.task_name, e.trial, e.seed, e.video});
    ojson artifact = ojson::object();
    try {
      artifact = ojson::parse(io::read_whole_file(ctx.artifact / "manifest.json")).at("files");
    } catch (const std::exception&) {
      artifact = ctx.artifact.string();
    }
    return {{"evaluator", "SimEvaluator"},
            {"artifact_files", artifact},
            {"tasks", tasks},
            {"execute_steps", o_.execute_steps},
            {"settle_steps", o_.settle_steps},
            {"noop_action", o_.noop_action},
            {"horizon", o_.horizon},
            {"image_size", o_.image_size ? ojson(*o_.image_size) : ojson()},
            {"denoising_steps", o_.denoising_steps},
            {"embodiment", o_.embodiment.describe()},
            {"video_camera", o_.video_camera},
            {"episodes", episodes}};
  }

  // Fresh: old results removed. --resume: the recorded episodes of the same plan, consolidated
  // into episodes.jsonl (so a second interruption loses nothing either).
  std::vector<EpisodeResult> prepare_output(const EvalContext& ctx,
                                            const std::vector<EpisodeSpec>& plan) const {
    const fs::path dir = ctx.out_dir;
    const ojson want = plan_json(ctx, plan);
    std::vector<EpisodeResult> done;
    if (ctx.resume && fs::exists(dir / "plan.json")) {
      const ojson had = ojson::parse(io::read_whole_file(dir / "plan.json"));
      for (const auto& [key, value] : want.items()) {
        if (!had.contains(key) || had[key] != value) {
          throw ConfigError(
              fmt::format("--resume: {} was recorded with a different `{}`; rerun without --resume to "
                          "start over",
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

  static std::vector<EpisodeSpec> remaining(const std::vector<EpisodeSpec>& plan,
                                            const std::vector<EpisodeResult>& done) {
    std::set<int64_t> have;
    for (const EpisodeResult& r : done) have.insert(r.index);
    std::vector<EpisodeSpec> out;
    for (const EpisodeSpec& s : plan)
      if (!have.count(s.index)) out.push_back(s);
    return out;
  }

  // Runs in the worker (after fork): loads the policy, builds the envs lazily per task.
  EpisodeFn make_worker(const Registry& registry, const EvalContext& ctx, const ShardOptions& so) const {
    const int64_t threads =
        o_.threads > 0
            ? o_.threads
            : std::max<int64_t>(1, static_cast<int64_t>(std::thread::hardware_concurrency()) / so.workers);
    models::set_compute_threads(static_cast<int>(threads));
    models::PredictOptions predict;
    predict.denoising_steps = o_.denoising_steps;
    auto policy = std::make_shared<ClosedLoopPolicy>(registry, ctx.load_policy(),
                                                     tasks_[0].task->info().control_hz, predict);
    auto embodiment = std::make_shared<EmbodimentMapping>(build_embodiment());
    std::pair<int, int> size{224, 224};
    if (o_.image_size) {
      size = {static_cast<int>((*o_.image_size)[0]), static_cast<int>((*o_.image_size)[1])};
    } else if (auto s = training_image_size(policy->policy())) {
      size = *s;
    } else if (policy->policy().env.image_width > 0) {
      size = {static_cast<int>(policy->policy().env.image_width),
              static_cast<int>(policy->policy().env.image_height)};
    }
    auto envs = std::make_shared<std::map<int64_t, std::unique_ptr<sim::Env>>>();
    RolloutOptions ro;
    ro.execute_steps = o_.execute_steps, ro.settle_steps = o_.settle_steps, ro.noop_action = o_.noop_action;
    ro.horizon = o_.horizon, ro.video_camera = o_.video_camera;
    const fs::path out_dir = ctx.out_dir;
    return [this, policy, embodiment, envs, size, ro, out_dir](const EpisodeSpec& spec) {
      auto& env = (*envs)[spec.task];
      if (!env) env = make_env(*tasks_[static_cast<size_t>(spec.task)].task, policy->cameras(), size);
      const std::string video =
          spec.video ? fmt::format("videos/{}/trial_{:03d}.mp4", spec.task_name, spec.trial) : std::string();
      return run_sim_episode(*env, *policy, *embodiment, spec, ro, out_dir, video);
    };
  }

  static std::unique_ptr<sim::Env> make_env(const sim::Task& task,
                                            const std::vector<std::string>& policy_cameras,
                                            std::pair<int, int> size) {
    sim::EnvOptions eo;
    eo.image_width = size.first, eo.image_height = size.second;
    std::vector<std::string> cameras;
    std::vector<std::string> offered;
    for (const std::string& c : task.info().cameras) offered.push_back(sim::observation_camera_name(c));
    for (const std::string& want : policy_cameras) {
      const auto it = std::find(offered.begin(), offered.end(), want);
      if (it == offered.end()) {
        throw ConfigError(fmt::format("task '{}' has no camera '{}' that the policy reads (it has: {})",
                                      task.info().name, want, join(offered)));
      }
      cameras.push_back(task.info().cameras[static_cast<size_t>(it - offered.begin())]);
    }
    eo.cameras = cameras;
    return task.make_env(eo);
  }

  EmbodimentMapping build_embodiment() const {
    EmbodimentMapping m;
    if (o_.embodiment.is_null()) return m;
    const EmbodimentLayout env = parse_embodiment_layout(*o_.embodiment.find("env"), "eval.embodiment.env");
    const EmbodimentLayout pol =
        parse_embodiment_layout(*o_.embodiment.find("policy"), "eval.embodiment.policy");
    m.state.emplace(env, pol, "eval.embodiment (observation.state: env -> policy)");
    m.action.emplace(pol, env, "eval.embodiment (action: policy -> env)");
    return m;
  }

  ojson header(const EvalContext& ctx) const {
    ojson tasks = ojson::array();
    for (const ResolvedTask& t : tasks_) tasks.push_back(t.path.string());
    std::string checkpoint;
    try {
      checkpoint =
          ojson::parse(io::read_whole_file(ctx.artifact / "manifest.json"))["info"].value("checkpoint", "");
    } catch (const std::exception&) {
    }
    return {{"artifact", ctx.artifact.string()},
            {"checkpoint", checkpoint},
            {"task_configs", tasks},
            {"trials_per_task", o_.trials},
            {"first_seed", sim::kEvalSeedBase + static_cast<uint64_t>(o_.first_trial)},
            {"execute_steps", o_.execute_steps},
            {"settle_steps", o_.settle_steps},
            {"horizon", o_.horizon},
            {"shard_by", o_.shard_by}};
  }

  static std::string crash_message(const EvalContext& ctx, const std::vector<WorkerFailure>& failures) {
    std::string m = "evaluation incomplete:";
    for (const WorkerFailure& f : failures) {
      std::vector<std::string> eps;
      for (const EpisodeSpec& e : f.unfinished) eps.push_back(fmt::format("{}#{}", e.task_name, e.trial));
      m += fmt::format("\n  worker {} {} with {} episode(s) unfinished ({}); log {}", f.worker, f.status,
                       f.unfinished.size(), join(eps), f.log.string());
      if (!f.error.empty())
        m +=
            "\n    " + f.error.substr(f.error.rfind('\n') == std::string::npos ? 0 : f.error.rfind('\n') + 1);
    }
    m += fmt::format("\nthe finished episodes are in {}; rerun with --resume to complete it",
                     (ctx.out_dir / "episodes.jsonl").string());
    return m;
  }

  Options o_;
  std::vector<ResolvedTask> tasks_;
};

}  // namespace

void register_eval(Registry& registry) {
  registry.declare_category<Evaluator>("Policy evaluations on an exported artifact.", "eval");
  register_offline_evaluators(registry);
  registry.add<Evaluator, SimEvaluator>("SimEvaluator",
                                        "Closed-loop rollouts in the built-in simulation suites: task x "
                                        "trial episodes from fixed evaluation states, "
                                        "sharded over worker processes; summary.json with Wilson intervals, "
                                        "episodes.jsonl, report.html, videos.");
}

}  // namespace fluxvla::eval
