// `fluxvla sim list|view|record|expert|export` and `fluxvla datagen sim`: the built-in simulation
// suite from the command line (docs/sim.md).
//   list     the shipped tasks (configs/sim/tasks/*.yaml): name, suite, description
//   view     a rendered frame of a task's initial state (PNG)
//   record   an expert rollout as an mp4 (one camera) plus a JSON summary
//   expert   the scripted expert's success rate over N seeds (JSON report)
//   export   the compiled scene of a task as MJCF
//   init-states  the evaluation initial states of a task (configs/sim/eval_states/<task>.json)
// TASK is a task config file, or a task name looked up in configs/sim/tasks/ under the working
// directory (then beside the binary's source tree, for runs from the build folder).
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <optional>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "commands.h"
#include "fluxvla/core/config_loader.h"
#include "fluxvla/core/error.h"
#include "fluxvla/core/options.h"
#include "fluxvla/core/registry.h"
#include "fluxvla/io/atomic_file_writer.h"
#include "fluxvla/io/png.h"
#include "fluxvla/io/video_encoder.h"
#include "fluxvla/sim/datagen.h"
#include "fluxvla/sim/env.h"
#include "fluxvla/sim/sim.h"
#include "modules.h"

namespace fluxvla::app {

namespace {

namespace fs = std::filesystem;
using nlohmann::ordered_json;

fs::path resolve_task(const std::string& task) {
  return sim::resolve_task_config(task, sim::shipped_task_dirs());
}

const Registry& registry() {
  static const Registry* r = [] {
    auto* reg = new Registry();
    register_all_modules(reg);
    return reg;
  }();
  return *r;
}

std::unique_ptr<sim::Task> load(const std::string& task) {
  return sim::load_task(registry(), resolve_task(task));
}

void cmd_list(bool as_json) {
  ordered_json out = ordered_json::array();
  std::vector<fs::path> files;
  for (const fs::path& d : sim::shipped_task_dirs()) {
    if (!fs::exists(d)) continue;
    for (const auto& e : fs::directory_iterator(d))
      if (e.path().extension() == ".yaml") files.push_back(e.path());
    break;  // the first folder that exists
  }
  std::sort(files.begin(), files.end());
  for (const fs::path& f : files) {
    const auto task = sim::load_task(registry(), f);
    const sim::TaskInfo& i = task->info();
    out.push_back({{"name", i.name},
                   {"suite", i.suite},
                   {"description", i.description},
                   {"action_space", sim::to_string(i.action_space)},
                   {"horizon", i.horizon},
                   {"cameras", i.cameras},
                   {"file", f.string()}});
  }
  if (as_json) {
    std::printf("%s\n", out.dump(1).c_str());
    return;
  }
  std::printf("%-22s %-9s %-15s %s\n", "task", "suite", "actions", "description");
  for (const auto& t : out) {
    std::printf("%-22s %-9s %-15s %s\n", t["name"].get<std::string>().c_str(),
                t["suite"].get<std::string>().c_str(), t["action_space"].get<std::string>().c_str(),
                t["description"].get<std::string>().c_str());
  }
}

void cmd_view(const std::string& task_name, uint64_t seed, const std::string& out, const std::string& camera,
              int size) {
  const auto task = load(task_name);
  auto env =
      task->make_env({.cameras = std::vector<std::string>{}, .image_width = size, .image_height = size});
  env->reset(seed);
  Array rgb;
  env->render(camera, &rgb);
  io::write_file_atomically(out, io::encode_png(rgb));
  std::printf("wrote %s: task %s seed %llu camera %s (%dx%d): \"%s\"\n", out.c_str(),
              task->info().name.c_str(), static_cast<unsigned long long>(seed), camera.c_str(), size, size,
              env->instruction().c_str());
}

void cmd_record(const std::string& task_name, uint64_t seed, const std::string& out,
                const std::string& camera, int size) {
  const auto task = load(task_name);
  auto env = task->make_env(
      {.cameras = std::vector<std::string>{camera}, .image_width = size, .image_height = size});
  const sim::EpisodeRecording rec =
      sim::record_episode(env.get(), seed, {}, static_cast<int64_t>(task->info().objects.size()));
  io::VideoEncoderOptions video;
  video.codec = io::VideoCodec::kH264;  // plays everywhere
  video.fps = static_cast<int>(task->info().control_hz);
  video.gop = 30;
  io::encode_video(out, rec.videos.at(0), video);
  std::printf("wrote %s: %lld steps, %s%s\n", out.c_str(), static_cast<long long>(rec.steps),
              rec.success ? "success" : "failure: ", rec.failure.c_str());
}

void cmd_expert(const std::string& task_name, int episodes, uint64_t seed, bool eval_seeds,
                const std::string& out) {
  const auto task = load(task_name);
  auto env = task->make_env({.cameras = std::vector<std::string>{}});
  const uint64_t first = eval_seeds ? sim::kEvalSeedBase + seed : seed;
  int64_t ok = 0, steps = 0;
  ordered_json failures = ordered_json::array();
  const auto t0 = std::chrono::steady_clock::now();
  for (int e = 0; e < episodes; ++e) {
    const sim::EpisodeRecording rec = sim::record_episode(env.get(), first + static_cast<uint64_t>(e), {},
                                                          static_cast<int64_t>(task->info().objects.size()));
    ok += rec.success;
    steps += rec.steps;
    if (!rec.success) failures.push_back({{"seed", first + static_cast<uint64_t>(e)}, {"why", rec.failure}});
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ordered_json r = {{"task", task->info().name},
                    {"suite", task->info().suite},
                    {"episodes", episodes},
                    {"first_seed", first},
                    {"successes", ok},
                    {"success_rate", static_cast<double>(ok) / episodes},
                    {"mean_steps", static_cast<double>(steps) / episodes},
                    {"ms_per_step", seconds * 1e3 / std::max<int64_t>(steps, 1)},
                    {"failures", failures}};
  if (!out.empty()) io::write_file_atomically(out, r.dump(1) + "\n");
  std::printf("%s: %lld/%d successful (%.1f%%), %.1f steps on average, %.2f ms per step (state only)\n",
              task->info().name.c_str(), static_cast<long long>(ok), episodes, 100.0 * ok / episodes,
              static_cast<double>(steps) / episodes, seconds * 1e3 / std::max<int64_t>(steps, 1));
}

void cmd_init_states(const std::string& task_name, int count, const std::string& out) {
  const auto task = load(task_name);
  auto env = task->make_env({.cameras = std::vector<std::string>{}});
  ordered_json j;
  j["task"] = task->info().name;
  j["format"] = "fluxvla.sim.eval_states/1";
  j["note"] =
      "Initial part poses of the evaluation seeds (first_seed + i), written by `fluxvla sim init-states`; "
      "tests check reset() still reproduces them.";
  j["first_seed"] = sim::kEvalSeedBase;
  std::vector<std::string> parts = task->info().objects;
  parts.insert(parts.end(), task->info().fixtures.begin(), task->info().fixtures.end());
  j["parts"] = parts;
  j["states"] = ordered_json::array();
  for (int i = 0; i < count; ++i) {
    env->reset(sim::kEvalSeedBase + static_cast<uint64_t>(i));
    ordered_json poses = ordered_json::array();
    for (double v : env->part_poses()) poses.push_back(std::round(v * 1e6) / 1e6);
    j["states"].push_back({{"seed", sim::kEvalSeedBase + static_cast<uint64_t>(i)},
                           {"instruction", env->instruction()},
                           {"poses", poses}});
  }
  io::write_file_atomically(out, j.dump(1) + "\n");
  std::printf("wrote %s: %d evaluation initial states of %s\n", out.c_str(), count,
              task->info().name.c_str());
}

}  // namespace

void add_sim_command(CLI::App* app) {
  auto* sim = app->add_subcommand(
      "sim", "The built-in simulation suite (MuJoCo): list, view, record, expert, export.");
  sim->require_subcommand(1);

  auto list_json = std::make_shared<bool>(false);
  auto* list = sim->add_subcommand("list", "List the shipped tasks (configs/sim/tasks/*.yaml).");
  list->add_flag("--json", *list_json, "Machine-readable output");
  list->callback([list_json] { cmd_list(*list_json); });

  struct ViewArgs {
    std::string task, out = "frame.png", camera = "agentview";
    uint64_t seed = 0;
    int size = 448;
  };
  auto v = std::make_shared<ViewArgs>();
  auto* view = sim->add_subcommand("view", "Render a task's initial state for a seed to a PNG.");
  view->add_option("task", v->task, "Task name or config file")->required();
  view->add_option("--seed", v->seed, "Initial-state seed")->capture_default_str();
  view->add_option("--out", v->out, "Output PNG")->capture_default_str();
  view->add_option("--camera", v->camera, "Camera (agentview, robot/wrist)")->capture_default_str();
  view->add_option("--size", v->size, "Square image size in pixels")
      ->capture_default_str()
      ->check(CLI::Range(16, 4096));
  view->callback([v] { cmd_view(v->task, v->seed, v->out, v->camera, v->size); });

  struct RecordArgs {
    std::string task, out = "episode.mp4", camera = "agentview", policy = "expert";
    uint64_t seed = 0;
    int size = 320;
  };
  auto r = std::make_shared<RecordArgs>();
  auto* record =
      sim->add_subcommand("record", "Roll out the scripted expert and write one camera as an H.264 mp4.");
  record->add_option("task", r->task, "Task name or config file")->required();
  record->add_option("--policy", r->policy, "Policy: expert (trained artifacts: `fluxvla eval`)")
      ->capture_default_str()
      ->check(CLI::IsMember({"expert"}));
  record->add_option("--seed", r->seed, "Initial-state seed")->capture_default_str();
  record->add_option("--out", r->out, "Output mp4")->capture_default_str();
  record->add_option("--camera", r->camera, "Camera")->capture_default_str();
  record->add_option("--size", r->size, "Square frame size (even, >= 32)")
      ->capture_default_str()
      ->check(CLI::Range(32, 2048));
  record->callback([r] {
    if (r->size % 2 != 0)
      throw InvalidArgument(fmt::format("--size {}: must be even (H.264 4:2:0)", r->size));
    cmd_record(r->task, r->seed, r->out, r->camera, r->size);
  });

  struct ExpertArgs {
    std::string task, out;
    int episodes = 100;
    uint64_t seed = 0;
    bool eval = false;
  };
  auto e = std::make_shared<ExpertArgs>();
  auto* expert = sim->add_subcommand(
      "expert", "The scripted expert's success rate over seeds (state only, no rendering).");
  expert->add_option("task", e->task, "Task name or config file")->required();
  expert->add_option("--episodes", e->episodes, "Seeds to run")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000000));
  expert->add_option("--seed", e->seed, "First seed")->capture_default_str();
  expert->add_flag("--eval-seeds", e->eval, "Use the evaluation initial states (seeds 1000000 + i)");
  expert->add_option("--out", e->out, "Also write the report as JSON");
  expert->callback([e] { cmd_expert(e->task, e->episodes, e->seed, e->eval, e->out); });

  struct InitArgs {
    std::string task, out;
    int count = 50;
  };
  auto ia = std::make_shared<InitArgs>();
  auto* init = sim->add_subcommand("init-states",
                                   "Write the evaluation initial states (seeds 1000000 + i) of a task as "
                                   "JSON (configs/sim/eval_states/).");
  init->add_option("task", ia->task, "Task name or config file")->required();
  init->add_option("--count", ia->count, "Number of states")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  init->add_option("--out", ia->out, "Output JSON")->required();
  init->callback([ia] { cmd_init_states(ia->task, ia->count, ia->out); });

  struct ExportArgs {
    std::string task, out = "scene.xml";
    std::optional<uint64_t> seed;
  };
  auto x = std::make_shared<ExportArgs>();
  auto* exp = sim->add_subcommand(
      "export",
      "Write a task's compiled scene as MJCF; with --seed, as that episode starts (keyframe 'initial').");
  exp->add_option("task", x->task, "Task name or config file")->required();
  exp->add_option("--seed", x->seed, "Place the parts as reset(seed) does and add the keyframe 'initial'");
  exp->add_option("--out", x->out, "Output .xml")->capture_default_str();
  exp->callback([x] {
    const auto task = load(x->task);
    io::write_file_atomically(x->out, x->seed ? task->scene_mjcf_at(*x->seed) : task->scene_mjcf());
    std::printf("wrote %s (%s%s)\n", x->out.c_str(), task->info().name.c_str(),
                x->seed ? fmt::format(", seed {}", *x->seed).c_str() : "");
  });
}

void add_datagen_sim_command(CLI::App* datagen) {
  struct Args {
    std::string config, task, out;
    int64_t episodes = -1, workers = -1;
    std::vector<std::string> overrides;
  };
  auto a = std::make_shared<Args>();
  auto* sim = datagen->add_subcommand(
      "sim",
      "Scripted-expert demonstrations of simulated tasks as a LeRobot dataset (only successful episodes are "
      "kept).\n"
      "CONFIG holds a `datagen:` section (see docs/sim.md); the options below override it.");
  sim->add_option("config", a->config, "Datagen config (configs/sim/datagen/*.yaml)")
      ->required()
      ->check(CLI::ExistingFile);
  sim->add_option("--task", a->task, "Only this task (name or config file)");
  sim->add_option("--episodes", a->episodes, "Successful episodes per task");
  sim->add_option("--workers", a->workers, "Worker processes");
  sim->add_option("--out", a->out, "Dataset root to create");
  sim->add_option("--set", a->overrides, "Override a config value (datagen.path=value), repeatable")
      ->take_all();
  sim->callback([a] {
    ConfigLoadOptions load;
    load.overrides = a->overrides;
    ConfigValue root = load_config(a->config, load);
    const ConfigValue* section = root.find("datagen");
    if (section == nullptr) throw ConfigError(fmt::format("{}: no `datagen:` section", a->config));
    ConfigValue block = *section;
    if (!a->task.empty())
      block.set("tasks", ConfigValue::list({ConfigValue::string(resolve_task(a->task).string())}));
    if (a->episodes > 0) block.set("episodes", ConfigValue::integer(a->episodes));
    if (a->workers > 0) block.set("workers", ConfigValue::integer(a->workers));
    if (!a->out.empty()) block.set("out", ConfigValue::string(a->out));
    ParseContext ctx{&registry()};
    const sim::DatagenOptions options = parse_options<sim::DatagenOptions>(block, "datagen", ctx);
    const sim::DatagenReport report =
        sim::run_datagen(registry(), options, fs::path(a->config).parent_path());
    io::write_file_atomically(fs::path(options.out) / "meta" / "datagen_report.json",
                              report.to_json() + "\n");
    for (const auto& t : report.tasks) {
      std::printf("%-22s %lld episodes kept, %lld/%lld rollouts successful, %lld frames\n", t.task.c_str(),
                  static_cast<long long>(t.kept_seeds.size()), static_cast<long long>(t.successes),
                  static_cast<long long>(t.attempts), static_cast<long long>(t.frames));
    }
    std::printf("wrote %s: %lld episodes, %lld frames in %.1f s (%.1f frames/s, %lld workers)\n",
                options.out.c_str(), static_cast<long long>(report.episodes),
                static_cast<long long>(report.frames), report.seconds,
                report.frames / std::max(report.seconds, 1e-9), static_cast<long long>(report.workers));
  });
}

}  // namespace fluxvla::app
