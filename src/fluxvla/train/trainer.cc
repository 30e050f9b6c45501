#include "fluxvla/train/trainer.h"

#include <unistd.h>

#include <map>
#include <memory>
#include <optional>
#include <sstream>
#include <vector>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "fluxvla/core/config_io.h"
#include "fluxvla/core/config_loader.h"
#include "fluxvla/core/error.h"
#include "fluxvla/core/logging.h"
#include "fluxvla/core/text.h"
#include "fluxvla/data/pipeline/data_config.h"
#include "fluxvla/data/tokenizers/tokenizer.h"
#include "fluxvla/io/atomic_file_writer.h"
#include "fluxvla/models/vla.h"
#include "fluxvla/models/weights.h"
#include "fluxvla/train/artifact.h"
#include "fluxvla/train/checkpoint_store.h"
#include "fluxvla/train/distributed.h"
#include "fluxvla/train/metrics_log.h"
#include "fluxvla/train/optimization.h"

namespace fluxvla::train {

namespace fs = std::filesystem;

void CheckpointOptions::validate() const {
  if (every_steps < 0) throw ConfigError("every_steps: must be >= 0");
  if (keep_last < 1) throw ConfigError("keep_last: must be >= 1");
}

void TrainOptions::validate() const {
  if (type != "Trainer")
    throw ConfigError(fmt::format("type: unknown runner '{}' (available: Trainer)", type));
  if (max_steps < 1) throw ConfigError("max_steps: must be >= 1");
  if (grad_accumulation_steps < 1) throw ConfigError("grad_accumulation_steps: must be >= 1");
  if (grad_clip_norm < 0) throw ConfigError("grad_clip_norm: must be >= 0");
  if (log_every_steps < 1) throw ConfigError("log_every_steps: must be >= 1");
  if (optimizer.is_null()) throw ConfigError("optimizer: required ({type: AdamW, lr: ...})");
  if (scheduler.is_null()) throw ConfigError("scheduler: required ({type: Constant} for none)");
}

void register_train(Registry& registry) { register_optimization(registry); }

namespace {

uint64_t step_seed(uint64_t seed, int64_t step, int64_t rank) {
  // SplitMix64 of the three: distinct streams per (step, rank), stable across runs.
  uint64_t z = seed ^ (0x9E3779B97F4A7C15ull * static_cast<uint64_t>(step + 1)) ^
               (0xBF58476D1CE4E5B9ull * static_cast<uint64_t>(rank + 1));
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return (z ^ (z >> 31)) & 0x7FFFFFFFFFFFFFFFull;
}

struct TrainerState {
  int64_t step = 0;  // optimizer steps done
  data::LoaderState loader;
  nlohmann::json to_json() const {
    return {{"step", step}, {"loader", {{"epoch", loader.epoch}, {"batch", loader.batch}}}};
  }
  static TrainerState from_json(const nlohmann::json& j, const std::string& where) {
    TrainerState s;
    try {
      s.step = j.at("step").get<int64_t>();
      s.loader.epoch = j.at("loader").at("epoch").get<int64_t>();
      s.loader.batch = j.at("loader").at("batch").get<int64_t>();
    } catch (const nlohmann::json::exception& e) {
      throw FormatError(fmt::format("{}: {}", where, e.what()));
    }
    return s;
  }
};

}  // namespace

namespace {

// ---- phase 1: the experiment's configuration, validated before anything is built -----------

struct ExperimentConfig {
  ConfigValue root;  // the merged config as loaded (overrides applied)
  TrainOptions options;
  ConfigValue optimizer, scheduler, model;  // resolved component blocks
  const ConfigValue* data = nullptr;        // root's `data` section
};

void parse_experiment(const Registry& registry, const TrainRequest& request, ExperimentConfig* cfg) {
  ParseContext ctx{&registry};
  const ConfigValue* train_section = cfg->root.find("train");
  const ConfigValue* model_section = cfg->root.find("model");
  cfg->data = cfg->root.find("data");
  for (const auto& [name, section] :
       {std::pair{"train", train_section}, std::pair{"model", model_section}, std::pair{"data", cfg->data}}) {
    if (section == nullptr) throw ConfigError(fmt::format("{}: no `{}` section", request.config_path, name));
  }
  cfg->options = parse_options<TrainOptions>(*train_section, "train", ctx);
  cfg->optimizer = registry.resolve(Optimizer::kRegistryCategory, cfg->options.optimizer, "train.optimizer");
  cfg->scheduler = registry.resolve(Scheduler::kRegistryCategory, cfg->options.scheduler, "train.scheduler");
  cfg->model = registry.resolve(models::VLA::kRegistryCategory, *model_section, "model");
}

// ---- phase 2: the run directory and what it resumes from ----------------------------------

fs::path run_directory(const ConfigValue& root, const TrainRequest& request) {
  if (request.resume_dir) return *request.resume_dir;
  if (request.run_dir) return *request.run_dir;
  const ConfigValue* run = root.find("run");
  const ConfigValue* name = run ? run->find("name") : nullptr;
  const ConfigValue* dir = run ? run->find("root") : nullptr;
  if (name == nullptr || !name->is_string()) throw ConfigError("run.name: required (or pass --run-dir)");
  return fs::path(dir && dir->is_string() ? dir->as_string() : "runs") / name->as_string();
}

// The checkpoint to resume from (--resume), or none for a fresh run; refuses to overwrite a run.
std::optional<fs::path> checkpoint_to_resume(const TrainRequest& request, const fs::path& run_dir,
                                             const CheckpointStore& checkpoints) {
  if (request.resume_dir) {
    std::optional<fs::path> latest = checkpoints.latest();
    if (!latest) {
      throw InvalidArgument(fmt::format("--resume {}: the run has no complete checkpoint", run_dir.string()));
    }
    return latest;
  }
  if (checkpoints.latest()) {
    throw InvalidArgument(
        fmt::format("{}: a run exists here; continue it with --resume {} or choose another run.name",
                    run_dir.string(), run_dir.string()));
  }
  return std::nullopt;
}

// ---- phase 4: one optimizer step ------------------------------------------------------------

struct StepOutcome {
  double loss = 0;  // mean over the micro-batches
  double lr = 0;
  double grad_norm = 0;  // before clipping; 0 when clipping is off
  double data_wait_s = 0, forward_s = 0, backward_s = 0, optimizer_s = 0, step_s = 0;
  std::map<std::string, double> metrics;  // the model's, averaged over micro-batches
};

double seconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

// Step metrics summed over a log window, averaged over steps and ranks when logged.
class LogWindow {
 public:
  void add(const StepOutcome& s) {
    sums_["loss"] += s.loss;
    sums_["grad_norm"] += s.grad_norm;
    sums_["time/forward_s"] += s.forward_s;
    sums_["time/backward_s"] += s.backward_s;
    sums_["time/optimizer_s"] += s.optimizer_s;
    for (const auto& [name, value] : s.metrics) sums_[name] += value;
    wait_s_ += s.data_wait_s;
    time_s_ += s.step_s;
    last_lr_ = s.lr;
    ++steps_;
  }
  const std::map<std::string, double>& sums() const { return sums_; }
  // This rank's per-step means, in sums() order.
  std::vector<double> means() const {
    std::vector<double> out;
    for (const auto& [name, value] : sums_) out.push_back(value / static_cast<double>(steps_));
    return out;
  }
  double mean_step_s() const { return time_s_ / static_cast<double>(steps_); }
  double mean_wait_s() const { return wait_s_ / static_cast<double>(steps_); }
  double wait_fraction() const { return wait_s_ / time_s_; }
  double last_lr() const { return last_lr_; }
  void clear() { *this = LogWindow(); }

 private:
  std::map<std::string, double> sums_;
  int64_t steps_ = 0;
  double wait_s_ = 0, time_s_ = 0, last_lr_ = 0;
};

// One run from setup to artifact. Construction is the setup (config, run directory, data,
// model, optimizer, restored state, the run's first files); run() trains and finishes.
class TrainingRun {
 public:
  TrainingRun(const Registry& registry, const TrainRequest& request)
      : registry_(registry),
        request_(request),
        cfg_{load_experiment(request)},
        dist_(DistributedEnv::from_environment()),
        lead_(dist_.rank() == 0) {
    parse_experiment(registry_, request_, &cfg_);
    run_dir_ = run_directory(cfg_.root, request_);
    checkpoints_.emplace(run_dir_ / "checkpoints", options().checkpoint.keep_last);
    resume_from_ = checkpoint_to_resume(request_, run_dir_, *checkpoints_);
    openblas_limited_ = models::set_compute_threads(static_cast<int>(options().threads.intra_op));
    torch::manual_seed(options().seed);
    build_data();
    build_model_and_optimizer();
    restore();
    write_run_files();
  }

  TrainResult run() {
    const auto t_start = std::chrono::steady_clock::now();
    const int64_t first_step = state_.step;
    double last_loss = 0;
    LogWindow window;
    for (int64_t step = state_.step; step < options().max_steps; ++step) {
      const StepOutcome outcome = train_step(step);
      last_loss = outcome.loss;
      window.add(outcome);
      const int64_t done = step + 1;
      if (done % options().log_every_steps == 0 || done == options().max_steps) {
        log_window(window, done, first_step, t_start);
        window.clear();
      }
      if (options().checkpoint.every_steps > 0 && done % options().checkpoint.every_steps == 0 &&
          done != options().max_steps) {
        save_checkpoint(done);
      }
    }
    return finish(first_step, last_loss);
  }

 private:
  static ExperimentConfig load_experiment(const TrainRequest& request) {
    ConfigLoadOptions load;
    load.overrides = request.overrides;
    ExperimentConfig cfg;
    cfg.root = load_config(request.config_path, load);
    return cfg;
  }
  const TrainOptions& options() const { return cfg_.options; }

  // This rank's shard of the data, its statistics, and the model dimensions of a first batch.
  void build_data() {
    pipeline_ = data::build_data_pipeline(registry_, *cfg_.data, "data");
    const data::Tokenizer* tokenizer = pipeline_.transforms->tokenizer();
    loader_ = pipeline_.make_loader(dist_.rank(), dist_.world_size());
    env_ = models::model_env_from_batch(loader_->next(), tokenizer != nullptr ? tokenizer->vocab_size() : 0);
  }

  void build_model_and_optimizer() {
    model_ = registry_.build<models::VLA>(cfg_.model, "model", env_);
    model_->train();
    dist_.broadcast_parameters(*model_);
    optimizer_factory_ = registry_.build<Optimizer>(cfg_.optimizer, "train.optimizer");
    scheduler_ = registry_.build<Scheduler>(cfg_.scheduler, "train.scheduler", options().max_steps);
    const std::vector<models::ParameterGroup> groups =
        model_->parameter_groups(optimizer_factory_->weight_decay());
    optimizer_ = optimizer_factory_->make(groups);
    for (const auto& g : groups) {
      trainable_.insert(trainable_.end(), g.params.begin(), g.params.end());
      trainable_names_.insert(trainable_names_.end(), g.names.begin(), g.names.end());
    }
    if (trainable_.empty()) throw ConfigError("model: no trainable parameters (everything frozen?)");
  }

  // Weights, optimizer state, step and data position of the checkpoint being resumed.
  void restore() {
    if (resume_from_) {
      const fs::path ck = *resume_from_;
      models::load_weights(*model_, ck / "model.safetensors");
      torch::load(*optimizer_, (ck / "optimizer.pt").string());
      state_ = TrainerState::from_json(nlohmann::json::parse(io::read_whole_file(ck / "trainer_state.json")),
                                       (ck / "trainer_state.json").string());
      if (lead_) {
        log_info("resuming {} at step {} (epoch {}, batch {})", ck.string(), state_.step, state_.loader.epoch,
                 state_.loader.batch);
      }
    }
    loader_->set_state(state_.loader);
  }

  // What the run saves first: the configs, statistics and model dimensions (rank 0).
  void write_run_files() {
    ConfigValue resolved = cfg_.root;
    resolved.set("data", pipeline_.resolved);
    resolved.set("model", cfg_.model);
    ConfigValue train_resolved = dump_options(options());
    train_resolved.set("optimizer", cfg_.optimizer);
    train_resolved.set("scheduler", cfg_.scheduler);
    resolved.set("train", train_resolved);
    // The thread policy as it took effect (train.threads holds the request).
    resolved.set(
        "runtime_threads",
        ConfigValue::map({{"torch_intra_op", ConfigValue::integer(torch::get_num_threads())},
                          {"openblas_limited", ConfigValue::boolean(openblas_limited_)},
                          {"loader_workers", ConfigValue::integer(pipeline_.options.loader.num_workers)},
                          {"world_size", ConfigValue::integer(dist_.world_size())}}));
    if (!lead_) return;
    fs::create_directories(run_dir_);
    if (!resume_from_)
      io::write_file_atomically(run_dir_ / "config.yaml", io::read_whole_file(request_.config_path));
    io::write_file_atomically(run_dir_ / "config.resolved.yaml", to_yaml(resolved));
    pipeline_.stats->save(run_dir_ / "stats.json");
    io::write_file_atomically(run_dir_ / "model_env.json", env_.to_json().dump(2) + "\n");
    metrics_ = std::make_unique<MetricsLog>(run_dir_, options().tensorboard);
  }

  // Forward / backward over the micro-batches, gradient averaging across ranks, the non-finite
  // check, clipping and the optimizer step.
  StepOutcome train_step(int64_t step) {
    const auto t0 = std::chrono::steady_clock::now();
    StepOutcome out;
    torch::manual_seed(step_seed(options().seed, step, dist_.rank()));
    out.lr = optimizer_factory_->base_lr() * scheduler_->factor(step);
    set_learning_rate(*optimizer_, out.lr);
    optimizer_->zero_grad();
    const auto micro_batches = static_cast<double>(options().grad_accumulation_steps);
    double loss_sum = 0;
    for (int64_t micro = 0; micro < options().grad_accumulation_steps; ++micro) {
      const Sample batch = loader_->next();
      out.data_wait_s += loader_->last_wait_s();
      auto tf = std::chrono::steady_clock::now();
      const models::ForwardOutput forward = model_->forward(models::batch_from_sample(batch));
      const torch::Tensor loss = forward.loss / micro_batches;
      out.forward_s += seconds_since(tf);
      tf = std::chrono::steady_clock::now();
      loss.backward();
      out.backward_s += seconds_since(tf);
      loss_sum += forward.loss.item<double>();
      for (const auto& [name, value] : forward.metrics) out.metrics[name] += value / micro_batches;
    }
    out.loss = loss_sum / micro_batches;
    dist_.average_gradients(trainable_);
    stop_on_non_finite(step, out.loss);
    if (options().grad_clip_norm > 0) {
      out.grad_norm = torch::nn::utils::clip_grad_norm_(trainable_, options().grad_clip_norm);
    }
    const auto t_opt = std::chrono::steady_clock::now();
    optimizer_->step();
    out.optimizer_s = seconds_since(t_opt);
    out.step_s = seconds_since(t0);
    return out;
  }

  // Every rank checks, all stop together, naming the first bad parameter. One synchronizing
  // check over all gradients (a NaN or inf anywhere makes the sum non-finite); only then the
  // per-parameter search that names the culprit.
  void stop_on_non_finite(int64_t step, double step_loss) {
    std::string bad = std::isfinite(step_loss) ? "" : "the loss";
    bool grads_suspect = false;
    if (bad.empty()) {
      std::vector<torch::Tensor> sums;
      sums.reserve(trainable_.size());
      for (const auto& p : trainable_) {
        if (p.grad().defined()) sums.push_back(p.grad().abs().sum().to(torch::kFloat64));
      }
      grads_suspect = !sums.empty() && !std::isfinite(torch::stack(sums).sum().item<double>());
    }
    if (grads_suspect) {
      for (size_t i = 0; i < trainable_.size(); ++i) {
        if (trainable_[i].grad().defined() && !torch::isfinite(trainable_[i].grad()).all().item<bool>()) {
          bad = "the gradient of parameter '" + trainable_names_[i] + "'";
          break;
        }
      }
    }
    if (dist_.any(!bad.empty())) {
      throw Error(fmt::format(
          "step {}: non-finite value in {} (rank {}; loss {}). Lower the learning rate, check the "
          "data statistics, or enable gradient clipping.",
          step, bad.empty() ? "another rank's gradients" : bad, dist_.rank(), step_loss));
    }
  }

  // Averages the window over ranks, checks the replicas agree, writes metrics.jsonl / TensorBoard
  // and the progress line (rank 0).
  void log_window(const LogWindow& window, int64_t done, int64_t first_step,
                  std::chrono::steady_clock::time_point t_start) {
    // Replica check: every rank's parameter checksum against the mean (0 when in sync).
    double checksum = 0;
    {
      torch::NoGradGuard no_grad;
      for (const auto& p : model_->parameters()) checksum += p.to(torch::kFloat64).sum().item<double>();
    }
    std::vector<double> values = window.means();
    values.push_back(checksum);
    values = dist_.mean(values);
    const double replica_divergence = dist_.active() ? dist_.max(std::abs(checksum - values.back())) : 0.0;
    values.pop_back();
    std::vector<std::pair<std::string, double>> row;
    double mean_loss = 0;
    size_t k = 0;
    for (const auto& [name, _] : window.sums()) {
      if (name == "loss") mean_loss = values[k];
      row.emplace_back(name, values[k++]);
    }
    const double step_time = window.mean_step_s();
    const double samples = static_cast<double>(pipeline_.options.loader.batch_size *
                                               options().grad_accumulation_steps * dist_.world_size());
    row.emplace_back("lr", window.last_lr());
    row.emplace_back("step_time_s", step_time);
    row.emplace_back("data_wait_s", window.mean_wait_s());
    row.emplace_back("samples_per_s", samples / step_time);
    row.emplace_back("epoch", static_cast<double>(loader_->state().epoch));
    if (dist_.active()) row.emplace_back("replica_divergence", replica_divergence);
    if (!lead_) return;
    metrics_->log(done, row);
    const double elapsed = seconds_since(t_start);
    const double eta =
        elapsed / static_cast<double>(done - first_step) * static_cast<double>(options().max_steps - done);
    const std::string line =
        fmt::format("step {}/{} loss {:.5f} lr {:.2e} {:.0f} samples/s data wait {:.0f}% ETA {}", done,
                    options().max_steps, mean_loss, window.last_lr(), samples / step_time,
                    100.0 * window.wait_fraction(), format_duration(eta));
    const bool terminal = request_.progress && ::isatty(STDERR_FILENO) != 0;
    if (terminal) {
      std::fprintf(stderr, "\r%s   ", line.c_str());
      if (done == options().max_steps) std::fprintf(stderr, "\n");
    } else if (request_.progress) {
      std::fprintf(stderr, "%s\n", line.c_str());
    }
  }

  // Atomic (staging directory, commit) on rank 0, between barriers so no rank runs ahead.
  void save_checkpoint(int64_t step) {
    dist_.barrier();
    if (lead_) {
      const fs::path staging = checkpoints_->begin(step);
      try {
        models::save_safetensors(*model_, staging / "model.safetensors");
        torch::save(*optimizer_, (staging / "optimizer.pt").string());
        TrainerState s{step, loader_->state()};
        io::write_file_atomically(staging / "trainer_state.json", s.to_json().dump(2) + "\n");
        checkpoints_->commit(staging);
      } catch (...) {
        checkpoints_->abort(staging);
        throw;
      }
    }
    dist_.barrier();
  }

  // The final checkpoint (unless a resumed run had nothing left to do) and the artifact.
  TrainResult finish(int64_t first_step, double last_loss) {
    if (first_step < options().max_steps || !checkpoints_->latest()) save_checkpoint(options().max_steps);
    TrainResult result;
    result.run_dir = run_dir_;
    result.steps = options().max_steps;
    result.last_loss = last_loss;
    result.eval_after_train = options().eval_after_train;
    if (lead_) result.artifact_dir = export_artifact(run_dir_);
    dist_.barrier();
    return result;
  }

  const Registry& registry_;
  const TrainRequest& request_;
  ExperimentConfig cfg_;
  Distributed dist_;
  const bool lead_;
  fs::path run_dir_;
  std::optional<CheckpointStore> checkpoints_;
  std::optional<fs::path> resume_from_;
  bool openblas_limited_ = false;
  data::DataPipeline pipeline_;
  std::unique_ptr<data::DataLoader> loader_;
  models::ModelEnv env_;
  std::shared_ptr<models::VLA> model_;
  std::unique_ptr<Optimizer> optimizer_factory_;
  std::unique_ptr<Scheduler> scheduler_;
  std::unique_ptr<torch::optim::Optimizer> optimizer_;
  std::vector<torch::Tensor> trainable_;
  std::vector<std::string> trainable_names_;
  TrainerState state_;
  std::unique_ptr<MetricsLog> metrics_;  // rank 0 only
};

}  // namespace

TrainResult run_training(const Registry& registry, const TrainRequest& request) {
  TrainingRun run(registry, request);
  return run.run();
}

}  // namespace fluxvla::train
