#include "fluxvla/train/trainer.h"

#include <unistd.h>

#include <map>
#include <sstream>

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

std::string format_duration(double s) {
  if (!std::isfinite(s) || s < 0) return "?";
  const int64_t t = static_cast<int64_t>(s + 0.5);
  if (t >= 3600) return fmt::format("{}h{:02d}m", t / 3600, (t / 60) % 60);
  if (t >= 60) return fmt::format("{}m{:02d}s", t / 60, t % 60);
  return fmt::format("{}s", t);
}

}  // namespace

TrainResult run_training(const Registry& registry, const TrainRequest& request) {
  ConfigLoadOptions load;
  load.overrides = request.overrides;
  const ConfigValue root = load_config(request.config_path, load);
  Distributed dist(DistributedEnv::from_environment());
  const bool lead = dist.rank() == 0;

  ParseContext ctx{&registry};
  const ConfigValue* train_section = root.find("train");
  const ConfigValue* model_section = root.find("model");
  const ConfigValue* data_section = root.find("data");
  for (const auto& [name, section] : {std::pair{"train", train_section}, std::pair{"model", model_section},
                                      std::pair{"data", data_section}}) {
    if (section == nullptr) throw ConfigError(fmt::format("{}: no `{}` section", request.config_path, name));
  }
  TrainOptions options = parse_options<TrainOptions>(*train_section, "train", ctx);
  const ConfigValue optimizer_cfg =
      registry.resolve(Optimizer::kRegistryCategory, options.optimizer, "train.optimizer");
  const ConfigValue scheduler_cfg =
      registry.resolve(Scheduler::kRegistryCategory, options.scheduler, "train.scheduler");
  const ConfigValue model_cfg = registry.resolve(models::VLA::kRegistryCategory, *model_section, "model");

  // Run directory.
  fs::path run_dir;
  if (request.resume_dir) {
    run_dir = *request.resume_dir;
  } else if (request.run_dir) {
    run_dir = *request.run_dir;
  } else {
    const ConfigValue* run = root.find("run");
    const ConfigValue* name = run ? run->find("name") : nullptr;
    const ConfigValue* dir = run ? run->find("root") : nullptr;
    if (name == nullptr || !name->is_string()) throw ConfigError("run.name: required (or pass --run-dir)");
    run_dir = fs::path(dir && dir->is_string() ? dir->as_string() : "runs") / name->as_string();
  }
  CheckpointStore checkpoints(run_dir / "checkpoints", options.checkpoint.keep_last);
  std::optional<fs::path> resume_from;
  if (request.resume_dir) {
    resume_from = checkpoints.latest();
    if (!resume_from) {
      throw InvalidArgument(fmt::format("--resume {}: the run has no complete checkpoint", run_dir.string()));
    }
  } else if (checkpoints.latest()) {
    throw InvalidArgument(
        fmt::format("{}: a run exists here; continue it with --resume {} or choose another run.name",
                    run_dir.string(), run_dir.string()));
  }

  const bool openblas = models::set_compute_threads(static_cast<int>(options.threads.intra_op));
  torch::manual_seed(options.seed);

  // Data (this rank's shard), statistics, model dimensions from a first batch.
  const data::DataPipeline pipeline = data::build_data_pipeline(registry, *data_section, "data");
  const data::Tokenizer* tokenizer = pipeline.transforms->tokenizer();
  std::unique_ptr<data::DataLoader> loader = pipeline.make_loader(dist.rank(), dist.world_size());
  const models::ModelEnv env =
      models::model_env_from_batch(loader->next(), tokenizer != nullptr ? tokenizer->vocab_size() : 0);

  std::shared_ptr<models::VLA> model = registry.build<models::VLA>(model_cfg, "model", env);
  model->train();
  dist.broadcast_parameters(*model);
  const std::unique_ptr<Optimizer> optimizer_factory =
      registry.build<Optimizer>(optimizer_cfg, "train.optimizer");
  const std::unique_ptr<Scheduler> scheduler =
      registry.build<Scheduler>(scheduler_cfg, "train.scheduler", options.max_steps);
  const std::vector<models::ParameterGroup> groups =
      model->parameter_groups(optimizer_factory->weight_decay());
  std::unique_ptr<torch::optim::Optimizer> optimizer = optimizer_factory->make(groups);
  std::vector<torch::Tensor> trainable;
  std::vector<std::string> trainable_names;
  for (const auto& g : groups) {
    trainable.insert(trainable.end(), g.params.begin(), g.params.end());
    trainable_names.insert(trainable_names.end(), g.names.begin(), g.names.end());
  }
  if (trainable.empty()) throw ConfigError("model: no trainable parameters (everything frozen?)");

  TrainerState state;
  if (resume_from) {
    const fs::path ck = *resume_from;
    models::load_weights(*model, ck / "model.safetensors");
    torch::load(*optimizer, (ck / "optimizer.pt").string());
    state = TrainerState::from_json(nlohmann::json::parse(io::read_whole_file(ck / "trainer_state.json")),
                                    (ck / "trainer_state.json").string());
    if (lead)
      log_info("resuming {} at step {} (epoch {}, batch {})", ck.string(), state.step, state.loader.epoch,
               state.loader.batch);
  }
  loader->set_state(state.loader);

  // What the run saves first: the configs, statistics and model dimensions.
  ConfigValue resolved = root;
  resolved.set("data", pipeline.resolved);
  resolved.set("model", model_cfg);
  ConfigValue train_resolved = dump_options(options);
  train_resolved.set("optimizer", optimizer_cfg);
  train_resolved.set("scheduler", scheduler_cfg);
  resolved.set("train", train_resolved);
  // The thread policy as it took effect (train.threads holds the request).
  resolved.set(
      "runtime_threads",
      ConfigValue::map({{"torch_intra_op", ConfigValue::integer(torch::get_num_threads())},
                        {"openblas_limited", ConfigValue::boolean(openblas)},
                        {"loader_workers", ConfigValue::integer(pipeline.options.loader.num_workers)},
                        {"world_size", ConfigValue::integer(dist.world_size())}}));
  if (lead) {
    fs::create_directories(run_dir);
    if (!resume_from)
      io::write_file_atomically(run_dir / "config.yaml", io::read_whole_file(request.config_path));
    io::write_file_atomically(run_dir / "config.resolved.yaml", to_yaml(resolved));
    pipeline.stats->save(run_dir / "stats.json");
    io::write_file_atomically(run_dir / "model_env.json", env.to_json().dump(2) + "\n");
  }
  std::unique_ptr<MetricsLog> metrics =
      lead ? std::make_unique<MetricsLog>(run_dir, options.tensorboard) : nullptr;

  const bool terminal = request.progress && lead && ::isatty(STDERR_FILENO) != 0;
  const auto t_start = std::chrono::steady_clock::now();
  const int64_t first_step = state.step;
  double last_loss = 0;
  // Accumulated over the log window, averaged over ranks when logged.
  std::map<std::string, double> window;
  int64_t window_steps = 0;
  double window_wait = 0, window_time = 0;

  auto save_checkpoint = [&](int64_t step) {
    dist.barrier();
    if (lead) {
      const fs::path staging = checkpoints.begin(step);
      try {
        models::save_safetensors(*model, staging / "model.safetensors");
        torch::save(*optimizer, (staging / "optimizer.pt").string());
        TrainerState s{step, loader->state()};
        io::write_file_atomically(staging / "trainer_state.json", s.to_json().dump(2) + "\n");
        checkpoints.commit(staging);
      } catch (...) {
        checkpoints.abort(staging);
        throw;
      }
    }
    dist.barrier();
  };

  for (int64_t step = state.step; step < options.max_steps; ++step) {
    const auto t0 = std::chrono::steady_clock::now();
    torch::manual_seed(step_seed(options.seed, step, dist.rank()));
    const double lr = optimizer_factory->base_lr() * scheduler->factor(step);
    set_learning_rate(*optimizer, lr);
    optimizer->zero_grad();
    double wait = 0, loss_sum = 0, forward_s = 0, backward_s = 0;
    std::map<std::string, double> step_metrics;
    auto since = [](std::chrono::steady_clock::time_point t) {
      return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
    };
    for (int64_t micro = 0; micro < options.grad_accumulation_steps; ++micro) {
      const Sample batch = loader->next();
      wait += loader->last_wait_s();
      auto tf = std::chrono::steady_clock::now();
      const models::ForwardOutput out = model->forward(models::batch_from_sample(batch));
      const torch::Tensor loss = out.loss / static_cast<double>(options.grad_accumulation_steps);
      forward_s += since(tf);
      tf = std::chrono::steady_clock::now();
      loss.backward();
      backward_s += since(tf);
      loss_sum += out.loss.item<double>();
      for (const auto& [name, value] : out.metrics)
        step_metrics[name] += value / static_cast<double>(options.grad_accumulation_steps);
    }
    const double step_loss = loss_sum / static_cast<double>(options.grad_accumulation_steps);
    dist.average_gradients(trainable);
    // Non-finite detection: every rank checks, all stop together, naming the first parameter.
    // One synchronizing check over all gradients (a NaN or inf anywhere makes the sum non-finite);
    // only then the per-parameter search that names the culprit.
    std::string bad = std::isfinite(step_loss) ? "" : "the loss";
    bool grads_suspect = false;
    if (bad.empty()) {
      std::vector<torch::Tensor> sums;
      sums.reserve(trainable.size());
      for (const auto& p : trainable) {
        if (p.grad().defined()) sums.push_back(p.grad().abs().sum().to(torch::kFloat64));
      }
      grads_suspect = !sums.empty() && !std::isfinite(torch::stack(sums).sum().item<double>());
    }
    if (grads_suspect) {
      for (size_t i = 0; i < trainable.size(); ++i) {
        if (trainable[i].grad().defined() && !torch::isfinite(trainable[i].grad()).all().item<bool>()) {
          bad = "the gradient of parameter '" + trainable_names[i] + "'";
          break;
        }
      }
    }
    if (dist.any(!bad.empty())) {
      throw Error(fmt::format(
          "step {}: non-finite value in {} (rank {}; loss {}). Lower the learning rate, check the "
          "data statistics, or enable gradient clipping.",
          step, bad.empty() ? "another rank's gradients" : bad, dist.rank(), step_loss));
    }
    double grad_norm = 0;
    if (options.grad_clip_norm > 0) {
      grad_norm = torch::nn::utils::clip_grad_norm_(trainable, options.grad_clip_norm);
    }
    const auto t_opt = std::chrono::steady_clock::now();
    optimizer->step();
    const double optimizer_s = since(t_opt);
    last_loss = step_loss;

    const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    window["loss"] += step_loss;
    window["grad_norm"] += grad_norm;
    window["time/forward_s"] += forward_s;
    window["time/backward_s"] += backward_s;
    window["time/optimizer_s"] += optimizer_s;
    for (const auto& [name, value] : step_metrics) window[name] += value;
    window_wait += wait;
    window_time += dt;
    ++window_steps;
    const int64_t done = step + 1;
    if (done % options.log_every_steps == 0 || done == options.max_steps) {
      // Replica check: every rank's parameter checksum against the mean (0 when in sync).
      double checksum = 0;
      {
        torch::NoGradGuard no_grad;
        for (const auto& p : model->parameters()) checksum += p.to(torch::kFloat64).sum().item<double>();
      }
      std::vector<double> values;
      for (const auto& [name, value] : window) values.push_back(value / static_cast<double>(window_steps));
      values.push_back(checksum);
      values = dist.mean(values);
      const double replica_divergence = dist.active() ? dist.max(std::abs(checksum - values.back())) : 0.0;
      values.pop_back();
      const double mean_loss =
          window.count("loss")
              ? values[static_cast<size_t>(std::distance(window.begin(), window.find("loss")))]
              : 0.0;
      std::vector<std::pair<std::string, double>> row;
      size_t k = 0;
      for (const auto& [name, _] : window) row.emplace_back(name, values[k++]);
      const double step_time = window_time / static_cast<double>(window_steps);
      const double samples = static_cast<double>(pipeline.options.loader.batch_size *
                                                 options.grad_accumulation_steps * dist.world_size());
      row.emplace_back("lr", lr);
      row.emplace_back("step_time_s", step_time);
      row.emplace_back("data_wait_s", window_wait / static_cast<double>(window_steps));
      row.emplace_back("samples_per_s", samples / step_time);
      row.emplace_back("epoch", static_cast<double>(loader->state().epoch));
      if (dist.active()) row.emplace_back("replica_divergence", replica_divergence);
      if (lead) {
        metrics->log(done, row);
        const double elapsed =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
        const double eta =
            elapsed / static_cast<double>(done - first_step) * static_cast<double>(options.max_steps - done);
        const std::string line =
            fmt::format("step {}/{} loss {:.5f} lr {:.2e} {:.0f} samples/s data wait {:.0f}% ETA {}", done,
                        options.max_steps, mean_loss, lr, samples / step_time,
                        100.0 * window_wait / window_time, format_duration(eta));
        if (terminal) {
          std::fprintf(stderr, "\r%s   ", line.c_str());
          if (done == options.max_steps) std::fprintf(stderr, "\n");
        } else if (request.progress) {
          std::fprintf(stderr, "%s\n", line.c_str());
        }
      }
      window.clear();
      window_steps = 0;
      window_wait = window_time = 0;
    }
    if (options.checkpoint.every_steps > 0 && done % options.checkpoint.every_steps == 0 &&
        done != options.max_steps) {
      save_checkpoint(done);
    }
  }
  if (first_step < options.max_steps || !checkpoints.latest()) save_checkpoint(options.max_steps);

  TrainResult result;
  result.run_dir = run_dir;
  result.steps = options.max_steps;
  result.last_loss = last_loss;
  result.eval_after_train = options.eval_after_train;
  if (lead) result.artifact_dir = export_artifact(run_dir);
  dist.barrier();
  return result;
}

}  // namespace fluxvla::train
