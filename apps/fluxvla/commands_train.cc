// `fluxvla train`, `fluxvla eval`, `fluxvla artifact export|inspect` (issue 7; docs/train.md).
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>

#include <fmt/format.h>

#include "commands.h"
#include "fluxvla/core/config_io.h"
#include "fluxvla/core/config_loader.h"
#include "fluxvla/core/error.h"
#include "fluxvla/core/process.h"
#include "fluxvla/data/lerobot/dataset.h"
#include "fluxvla/data/pipeline/data_config.h"
#include "fluxvla/eval/evaluator.h"
#include "fluxvla/models/tensor_convert.h"
#include "fluxvla/train/artifact.h"
#include "fluxvla/train/trainer.h"
#include "modules.h"

namespace fluxvla::app {

namespace {

namespace fs = std::filesystem;

std::string self_exe() {
  std::error_code ec;
  const fs::path p = fs::read_symlink("/proc/self/exe", ec);
  if (ec) throw IoError("cannot locate the fluxvla executable (/proc/self/exe)");
  return p.string();
}

struct TrainArgs {
  std::string config;
  std::vector<std::string> overrides;
  std::string resume;
  std::string run_dir;
  int nproc = 1;
  bool no_eval = false;
};

std::vector<std::string> eval_argv(const fs::path& artifact, const TrainArgs& a) {
  std::vector<std::string> argv = {self_exe(), "eval", artifact.string(), "--config", a.config};
  for (const auto& o : a.overrides) argv.insert(argv.end(), {"--set", o});
  return argv;
}

int run_eval_process(const fs::path& artifact, const TrainArgs& a) {
  std::fprintf(stderr, "eval-after-train: running `fluxvla eval %s` in a fresh process\n",
               artifact.string().c_str());
  return wait_exit_code(spawn_process(eval_argv(artifact, a), {}));
}

// `--nproc N`: N local ranks of this same command, torchrun-style environment, a FileStore.
int launch_local_ranks(const TrainArgs& a, const std::vector<std::string>& child_args) {
  const fs::path tmp = fs::temp_directory_path() / fmt::format("fluxvla-train-{}", ::getpid());
  fs::create_directories(tmp);
  const fs::path store = tmp / "store";
  const fs::path result = tmp / "result";
  std::vector<pid_t> pids;
  for (int r = 0; r < a.nproc; ++r) {
    pids.push_back(spawn_process(
        child_args,
        {fmt::format("RANK={}", r), fmt::format("LOCAL_RANK={}", r), fmt::format("WORLD_SIZE={}", a.nproc),
         "FLUXVLA_STORE_FILE=" + store.string(), "FLUXVLA_RESULT_FILE=" + result.string()}));
  }
  int failed_rank = -1, failed_code = 0;
  std::vector<bool> done(pids.size(), false);
  for (size_t finished = 0; finished < pids.size(); ++finished) {
    int status = 0;
    const pid_t pid = ::wait(&status);
    if (pid < 0) break;
    const auto it = std::find(pids.begin(), pids.end(), pid);
    if (it == pids.end()) continue;
    const int rank = static_cast<int>(it - pids.begin());
    done[rank] = true;
    const int code =
        WIFEXITED(status) ? WEXITSTATUS(status) : 128 + (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
    if (code != 0 && failed_rank < 0) {
      failed_rank = rank, failed_code = code;
      for (size_t r = 0; r < pids.size(); ++r) {
        if (!done[r]) ::kill(pids[r], SIGTERM);  // one rank failed: end the job
      }
    }
  }
  std::string run_dir;
  std::ifstream(result) >> run_dir;
  std::error_code ec;
  fs::remove_all(tmp, ec);
  if (failed_rank >= 0) {
    std::fprintf(stderr,
                 "fluxvla train: rank %d failed (exit code %d); the other ranks were stopped. Its error is "
                 "above.\n",
                 failed_rank, failed_code);
    return failed_code;
  }
  if (!a.no_eval && !run_dir.empty()) {
    const ConfigValue cfg = load_yaml_file((fs::path(run_dir) / "config.resolved.yaml").string());
    const ConfigValue* t = cfg.find("train");
    const ConfigValue* e = t ? t->find("eval_after_train") : nullptr;
    if (e && e->is_bool() && e->as_bool()) return run_eval_process(fs::path(run_dir) / "artifact", a);
  }
  return 0;
}

}  // namespace

void add_train_command(CLI::App* app) {
  auto a = std::make_shared<TrainArgs>();
  auto* train = app->add_subcommand(
      "train",
      "Train the experiment CONFIG: writes runs/<name>/ (configs, stats.json, metrics.jsonl, TensorBoard "
      "events,\n"
      "checkpoints/, artifact/), then, if train.eval_after_train, runs `fluxvla eval` on the artifact in a\n"
      "fresh process. --nproc N trains data-parallel on N local processes (c10d Gloo); multi-node: set\n"
      "RANK, WORLD_SIZE, LOCAL_RANK, MASTER_ADDR, MASTER_PORT yourself, as torchrun does.");
  train->add_option("config", a->config, "Experiment config (YAML)")->required()->check(CLI::ExistingFile);
  train->add_option("--set", a->overrides, "Override a config value: path=value (repeatable).")->take_all();
  train->add_option("--resume", a->resume, "Continue the run in this directory from its latest checkpoint.");
  train->add_option("--run-dir", a->run_dir, "Run directory (default: run.root / run.name from the config).");
  train->add_option("--nproc", a->nproc, "Local data-parallel processes.")->check(CLI::Range(1, 64));
  train->add_flag("--no-eval", a->no_eval, "Skip eval-after-train.");
  train->callback([a] {
    if (a->nproc > 1 && std::getenv("WORLD_SIZE") == nullptr) {
      std::vector<std::string> child = {self_exe(), "train", a->config, "--no-eval"};
      for (const auto& o : a->overrides) child.insert(child.end(), {"--set", o});
      if (!a->resume.empty()) child.insert(child.end(), {"--resume", a->resume});
      if (!a->run_dir.empty()) child.insert(child.end(), {"--run-dir", a->run_dir});
      const int code = launch_local_ranks(*a, child);
      if (code != 0) std::exit(code);
      return;
    }
    Registry registry;
    register_all_modules(&registry);
    train::TrainRequest request;
    request.config_path = a->config;
    request.overrides = a->overrides;
    if (!a->resume.empty()) request.resume_dir = a->resume;
    if (!a->run_dir.empty()) request.run_dir = a->run_dir;
    const train::TrainResult result = train::run_training(registry, request);
    if (const char* file = std::getenv("FLUXVLA_RESULT_FILE");
        file != nullptr && !result.artifact_dir.empty()) {
      std::ofstream(file) << result.run_dir.string() << "\n";
    }
    if (result.artifact_dir.empty()) return;  // ranks > 0
    std::printf("trained %lld steps, last loss %.6g\nrun: %s\nartifact: %s\n",
                static_cast<long long>(result.steps), result.last_loss, result.run_dir.c_str(),
                result.artifact_dir.c_str());
    std::fflush(stdout);
    if (result.eval_after_train && !a->no_eval) {
      const int code = run_eval_process(result.artifact_dir, *a);
      if (code != 0) std::exit(code);
    }
  });
}

void add_eval_command(CLI::App* app) {
  struct EvalArgs {
    std::string artifact, config, out;
    std::vector<std::string> overrides;
    int64_t workers = 0, video = -1;
    bool resume = false, no_progress = false;
  };
  auto a = std::make_shared<EvalArgs>();
  auto* eval = app->add_subcommand(
      "eval",
      "Evaluate an exported artifact with the `eval` section of --config (default: the artifact's own\n"
      "config): OfflineActionError (action error on held-out episodes) or SimEvaluator (closed loop in the\n"
      "built-in simulator; docs/eval.md). Results: <run>/eval/<checkpoint>/ (or --out): summary.json, and "
      "for\n"
      "closed loop also tasks.json, episodes.jsonl, report.html, videos/, workers/ (per-worker logs).\n"
      "Exit status 1 when a worker crashed (its unfinished episodes are listed; --resume completes the "
      "run).");
  eval->add_option(
          "artifact", a->artifact,
          "Artifact folder (runs/<name>/artifact); may be omitted when the eval section sets `expert` "
          "(a scripted expert acts instead; then --config and --out are required)")
      ->check(CLI::ExistingDirectory);
  eval->add_option("--config", a->config, "Config whose `eval` section to run")->check(CLI::ExistingFile);
  eval->add_option("--set", a->overrides, "Override a value of --config: path=value (repeatable).")
      ->take_all();
  eval->add_option("--out", a->out, "Output folder (default: <artifact>/../eval/<checkpoint>).");
  eval->add_option(
          "--workers", a->workers,
          "Closed loop: worker processes (default: the config's; results are identical for any number).")
      ->check(CLI::PositiveNumber);
  eval->add_option("--video", a->video,
                   "Closed loop: rollout videos recorded per task (default: the config's).")
      ->check(CLI::NonNegativeNumber);
  eval->add_flag(
      "--resume", a->resume,
      "Closed loop: continue an interrupted evaluation in the same output folder (the plan must match).");
  eval->add_flag("--no-progress", a->no_progress, "No progress line on stderr.");
  eval->callback([a] {
    Registry registry;
    register_all_modules(&registry);
    models::set_compute_threads(1);
    ConfigValue eval_cfg;
    fs::path config_dir;
    if (!a->config.empty()) {
      ConfigLoadOptions o;
      o.overrides = a->overrides;
      const ConfigValue root = load_config(a->config, o);
      if (const ConfigValue* e = root.find("eval")) eval_cfg = *e;
      config_dir = fs::path(a->config).parent_path();
    } else if (!a->artifact.empty()) {
      ConfigLoadOptions o;
      o.overrides = a->overrides;
      const ConfigValue root = load_config((fs::path(a->artifact) / "config.resolved.yaml").string(), o);
      if (const ConfigValue* e = root.find("eval")) eval_cfg = *e;
    }
    if (a->artifact.empty()) {
      const ConfigValue* expert = eval_cfg.is_map() ? eval_cfg.find("expert") : nullptr;
      if (!expert || !expert->is_string() || expert->as_string().empty() || a->out.empty())
        throw ConfigError("eval: name an ARTIFACT, or set eval.expert with --config and --out");
    }
    if (eval_cfg.is_null())
      throw ConfigError(
          "eval: no `eval` section ({type: OfflineActionError | SimEvaluator | EnvBridgeEvaluator, ...}) to "
          "run");
    std::unique_ptr<eval::Evaluator> evaluator = registry.build<eval::Evaluator>(eval_cfg, "eval");
    std::string checkpoint = "artifact";
    if (!a->artifact.empty()) {
      const train::ArtifactManifest m = train::read_manifest(a->artifact);
      if (!m.info.value("checkpoint", std::string()).empty())
        checkpoint = m.info.value("checkpoint", std::string());
    }
    const fs::path out =
        !a->out.empty() ? fs::path(a->out) : fs::path(a->artifact).parent_path() / "eval" / checkpoint;
    eval::EvalContext ctx = eval::make_eval_context(registry, a->artifact, out);
    ctx.config_dir = config_dir;
    if (a->workers > 0) ctx.workers = a->workers;
    if (a->video >= 0) ctx.videos = a->video;
    ctx.resume = a->resume;
    ctx.progress = !a->no_progress;
    const nlohmann::ordered_json summary = evaluator->evaluate(registry, ctx);
    std::printf("%s\nwrote %s\n", summary.dump(2).c_str(), (out / "summary.json").c_str());
    if (fs::exists(out / "report.html")) std::printf("report: %s\n", (out / "report.html").c_str());
  });
}

void add_artifact_command(CLI::App* app) {
  auto* artifact = app->add_subcommand("artifact", "Export or inspect self-contained policy artifacts.");
  artifact->require_subcommand(1);
  auto run_dir = std::make_shared<std::string>();
  auto checkpoint = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  auto keep_lora = std::make_shared<bool>(false);
  auto* exp = artifact->add_subcommand(
      "export",
      "Write RUN_DIR/artifact from the latest (or --checkpoint) checkpoint: weights, resolved config,\n"
      "statistics, tokenizer files, manifest.json with SHA-256 of every file. LoRA adapters\n"
      "(model.lora) are merged into the weights unless --keep-lora.");
  exp->add_option("run_dir", *run_dir, "Run directory")->required()->check(CLI::ExistingDirectory);
  exp->add_option("--checkpoint", *checkpoint, "Checkpoint folder (default: checkpoints/latest)");
  exp->add_option("--out", *out, "Artifact folder (default: RUN_DIR/artifact)");
  exp->add_flag("--keep-lora", *keep_lora,
                "Keep LoRA adapters separate (config and weights as trained) instead of merging them");
  exp->callback([run_dir, checkpoint, out, keep_lora] {
    const fs::path dest = train::export_artifact(
        *run_dir, checkpoint->empty() ? std::nullopt : std::optional<fs::path>(*checkpoint),
        out->empty() ? std::nullopt : std::optional<fs::path>(*out), *keep_lora);
    std::printf("wrote %s\n", dest.c_str());
  });
  struct PredictArgs {
    std::string artifact, dataset;
    int64_t episode = 0, frame = 0;
    WireObservationPrediction wire;
  };
  auto pa = std::make_shared<PredictArgs>();
  auto* predict = artifact->add_subcommand(
      "predict",
      "The inference path, from the artifact alone. On recorded frames (--dataset): feed frames 0..FRAME\n"
      "of EPISODE of a LeRobot dataset as live observations (OnlineAdapter: the artifact's windows and\n"
      "transforms), predict at FRAME and print the robot-space action chunk as JSON. On one wire-format\n"
      "observation (--observation OBS.msgpack: the bytes a v1 serving client sends as obs_data,\n"
      "docs/serving.md): write the robot-space chunk float32 [H, D] as .npy (--out); served, the same\n"
      "observation gives the same chunk.");
  predict->add_option("artifact", pa->artifact, "Artifact folder")->required()->check(CLI::ExistingDirectory);
  auto* dataset_opt = predict->add_option("--dataset", pa->dataset, "LeRobot dataset root");
  predict->add_option("--episode", pa->episode, "Episode index")->capture_default_str();
  predict->add_option("--frame", pa->frame, "Frame to predict at")->capture_default_str();
  auto* obs_opt =
      predict->add_option("--observation", pa->wire.observation, "msgpack observation map (wire format)")
          ->check(CLI::ExistingFile)
          ->excludes(dataset_opt);
  predict->add_option("--out", pa->wire.out, "--observation: output .npy (robot units)")
      ->capture_default_str();
  predict->add_option("--model-out", pa->wire.model_out,
                      "--observation: also the model-space chunk [H, D_m]");
  predict->add_option("--seed", pa->wire.seed, "--observation: sampling noise seed")->capture_default_str();
  predict->add_option("--fps", pa->wire.fps, "--observation: observation rate (0: the training dataset's)")
      ->check(CLI::NonNegativeNumber);
  predict
      ->add_option("--denoising-steps", pa->wire.denoising_steps,
                   "Flow-matching Euler steps (0: the model's)")
      ->check(CLI::NonNegativeNumber);
  (void)obs_opt;
  predict->callback([pa] {
    if (!pa->wire.observation.empty()) {
      pa->wire.artifact = pa->artifact;
      predict_wire_observation(pa->wire);
      return;
    }
    if (pa->dataset.empty()) throw CLI::RequiredError("--dataset or --observation");
    Registry registry;
    register_all_modules(&registry);
    train::Policy policy = train::load_policy(registry, pa->artifact);
    auto dataset = data::lerobot::LeRobotDataset::open(pa->dataset);
    const ConfigValue* data_cfg = policy.config.find("data");
    auto adapter = data::build_online_adapter(registry, *data_cfg, policy.stats, dataset->info().fps);
    const data::DataOptions options =
        parse_options<data::DataOptions>(*data_cfg, "data", ParseContext{&registry});
    const std::unique_ptr<data::Collator> collator = registry.build(options.collator);
    std::vector<std::string> keys = {"task"};
    for (const auto& f : dataset->info().features) {
      if (f.key != "action" && !data::lerobot::is_default_feature(f.key)) keys.push_back(f.key);
    }
    Sample model_input;
    for (int64_t f = 0; f <= pa->frame; ++f)
      model_input = adapter->prepare(dataset->frame(pa->episode, f, keys));
    const torch::NoGradGuard no_grad;
    const torch::Tensor pred =
        policy.model->predict_action(models::batch_from_sample(collator->collate({model_input})), {});
    const Array robot = adapter->postprocess(models::array_from_tensor(pred[0]));
    nlohmann::json rows = nlohmann::json::array();
    for (int64_t h = 0; h < robot.dim(0); ++h) {
      nlohmann::json row = nlohmann::json::array();
      for (int64_t d = 0; d < robot.dim(1); ++d) row.push_back(robot.at<float>({h, d}));
      rows.push_back(row);
    }
    std::printf(
        "%s\n",
        nlohmann::json({{"episode", pa->episode}, {"frame", pa->frame}, {"action", rows}}).dump().c_str());
  });

  auto path = std::make_shared<std::string>();
  auto* inspect =
      artifact->add_subcommand("inspect", "Verify an artifact's files against its manifest and print it.");
  inspect->add_option("path", *path, "Artifact folder")->required();
  inspect->callback([path] {
    const train::ArtifactManifest m = train::verify_artifact(*path);
    std::printf("artifact %s: verified (%zu files)\nformat: %s\nengine: %s\nmodel: %s\ninfo: %s\nfiles:\n",
                path->c_str(), m.files.size(), m.format.c_str(), m.engine_version.c_str(),
                m.model_type.c_str(), m.info.dump(2).c_str());
    for (const auto& [rel, f] : m.files) {
      std::printf("  %-40s %10lld B  sha256 %s\n", rel.c_str(), static_cast<long long>(f.bytes),
                  f.sha256.c_str());
    }
  });
}

}  // namespace fluxvla::app
