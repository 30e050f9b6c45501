#include "fluxvla/sim/datagen.h"

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <set>
#include <string_view>
#include <thread>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "fluxvla/core/config_io.h"
#include "fluxvla/core/config_loader.h"
#include "fluxvla/core/error.h"
#include "fluxvla/core/logging.h"
#include "fluxvla/core/text.h"
#include "fluxvla/data/lerobot/writer.h"
#include "fluxvla/io/atomic_file_writer.h"
#include "fluxvla/io/npy.h"
#include "fluxvla/io/video_encoder.h"

namespace fluxvla::sim {

namespace fs = std::filesystem;
using nlohmann::json;
using nlohmann::ordered_json;

namespace {

data::lerobot::FormatVersion format_version(const std::string& f) {
  return f == "v2.1" ? data::lerobot::FormatVersion::kV21 : data::lerobot::FormatVersion::kV30;
}

// The numeric per-frame keys of a recording, in the dataset's feature order.
const char* const kFrameKeys[] = {"observation.state",
                                  "observation.joint_state",
                                  "observation.privileged.object_poses",
                                  "action",
                                  "next.reward",
                                  "next.success"};

}  // namespace

namespace {

void validate_preset(const std::string& codec, const std::string& preset) {
  if (codec == "av1") {
    int value = -1;
    const auto [end, ec] = std::from_chars(preset.data(), preset.data() + preset.size(), value);
    if (ec != std::errc() || end != preset.data() + preset.size() || value < 0 || value > 13)
      throw ConfigError(fmt::format("preset '{}': SVT-AV1 presets are 0 ... 13 (higher is faster)", preset));
    return;
  }
  static const std::array<std::string_view, 10> x264 = {"ultrafast", "superfast", "veryfast", "faster",
                                                        "fast",      "medium",    "slow",     "slower",
                                                        "veryslow",  "placebo"};
  if (std::find(x264.begin(), x264.end(), preset) == x264.end())
    throw ConfigError(
        fmt::format("preset '{}': x264 presets are ultrafast, superfast, veryfast, faster, fast, "
                    "medium, slow, slower, veryslow, placebo",
                    preset));
}

}  // namespace

void DatagenOptions::validate() const {
  if (tasks.empty()) throw ConfigError("tasks: at least one task config");
  if (episodes < 1) throw ConfigError(fmt::format("episodes = {}: must be >= 1", episodes));
  if (workers < 1 || workers > 64)
    throw ConfigError(fmt::format("workers = {}: must be in [1, 64]", workers));
  if (out.empty()) throw ConfigError("out: required");
  if (format != "v3.0" && format != "v2.1")
    throw ConfigError(fmt::format("format '{}': use v3.0 or v2.1", format));
  if (codec != "av1" && codec != "h264") throw ConfigError(fmt::format("codec '{}': use av1 or h264", codec));
  const int64_t min_size = codec == "av1" ? 64 : 32;  // SVT-AV1 refuses frames below 64 x 64
  if (image_width < min_size || image_height < min_size || image_width % 2 || image_height % 2) {
    throw ConfigError(fmt::format("image_width x image_height = {} x {}: must be even and >= {} for {}",
                                  image_width, image_height, min_size, codec));
  }
  if (seed >= kEvalSeedBase) {
    throw ConfigError(
        fmt::format("seed = {}: seeds >= {} are the evaluation initial states; demonstrations use lower "
                    "seeds",
                    seed, kEvalSeedBase));
  }
  if (!(max_attempts_factor >= 1)) throw ConfigError("max_attempts_factor: must be >= 1");
  if (crf < 0 || crf > 63) throw ConfigError(fmt::format("crf = {}: must be in [0, 63]", crf));
  if (preset) validate_preset(codec, *preset);
  if (waypoint_noise < 0 || action_noise < 0 || light_jitter < 0 || camera_jitter < 0 || mass_jitter < 0 ||
      friction_jitter < 0)
    throw ConfigError("noise and jitter values must be >= 0");
  if (mass_jitter >= 1 || friction_jitter >= 1)
    throw ConfigError("mass_jitter and friction_jitter must be < 1");
}

std::string DatagenReport::to_json() const {
  ordered_json j;
  j["episodes"] = episodes;
  j["frames"] = frames;
  j["seconds"] = seconds;
  j["frames_per_s"] = seconds > 0 ? static_cast<double>(frames) / seconds : 0.0;
  j["workers"] = workers;
  j["tasks"] = ordered_json::array();
  for (const auto& t : tasks) {
    j["tasks"].push_back({{"task", t.task},
                          {"attempts", t.attempts},
                          {"successes", t.successes},
                          {"success_rate", t.attempts ? static_cast<double>(t.successes) / t.attempts : 0.0},
                          {"failed_seeds", t.failed_seeds},
                          {"kept_seeds", t.kept_seeds},
                          {"frames", t.frames}});
  }
  return j.dump(1);
}

std::unique_ptr<Task> load_task(const Registry& registry, const fs::path& path) {
  ConfigValue root = load_config(path.string());
  const ConfigValue* block = root.find("task");
  return registry.build<Task>(block != nullptr ? *block : root, block != nullptr ? "task" : "");
}

std::vector<fs::path> shipped_task_dirs() {
  std::vector<fs::path> dirs = {fs::current_path() / "configs" / "sim" / "tasks"};
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    for (fs::path p = exe.parent_path(); !p.empty() && p != p.root_path(); p = p.parent_path()) {
      if (fs::exists(p / "configs" / "sim" / "tasks")) {
        dirs.push_back(p / "configs" / "sim" / "tasks");
        break;
      }
    }
  }
  return dirs;
}

fs::path resolve_task_config(const std::string& task, const std::vector<fs::path>& dirs,
                             const fs::path& base_dir) {
  if (!base_dir.empty() && fs::path(task).is_relative() && fs::exists(base_dir / task))
    return base_dir / task;
  if (fs::exists(task) && !fs::is_directory(task)) return task;
  std::vector<std::string> known;
  for (const fs::path& d : dirs) {
    const fs::path p = d / (task + ".yaml");
    if (fs::exists(p)) return p;
    if (fs::is_directory(d)) {
      for (const auto& e : fs::directory_iterator(d))
        if (e.path().extension() == ".yaml") known.push_back(e.path().stem().string());
    }
  }
  std::sort(known.begin(), known.end());
  known.erase(std::unique(known.begin(), known.end()), known.end());
  throw ConfigError(
      fmt::format("no task config '{}': not a file, and no shipped task of that name{} (tasks: {})", task,
                  did_you_mean(task, known), join(known)));
}

EpisodeRecording record_episode(Env* env, uint64_t seed, const ExpertOptions& expert_options,
                                int64_t object_slots) {
  EpisodeRecording rec;
  env->reset(seed);
  ExpertOptions eo = expert_options;
  eo.seed = seed;
  auto expert = env->make_expert(eo);
  const TaskInfo& info = env->info();
  rec.cameras = env->cameras();
  std::vector<std::vector<Array>> camera_frames(rec.cameras.size());
  std::vector<double> action(static_cast<size_t>(info.action_dim));
  while (true) {
    Sample obs;
    env->observe(&obs);
    if (!expert->act(*env, action.data())) {
      rec.failure = "expert gave up in " + expert->phase();
      break;
    }
    const StepResult r = env->step(action);
    Sample frame;
    frame.set("observation.state", obs.array("observation.state"));
    frame.set("observation.joint_state", obs.array("observation.joint_state"));
    const Array& poses = obs.array("observation.privileged.object_poses");
    Array padded = Array::zeros(DType::kFloat32, {7 * object_slots});
    std::memcpy(padded.raw_mutable(), poses.raw(), std::min(poses.nbytes(), padded.nbytes()));
    frame.set("observation.privileged.object_poses", padded);
    std::vector<float> a(action.begin(), action.end());
    frame.set("action", Array::from_vector(a, {info.action_dim}));
    frame.set("next.reward", Array::from_vector<float>({static_cast<float>(r.reward)}, {1}));
    frame.set("next.success", Array::from_bools({r.success}, {1}));
    frame.set("task", env->instruction());
    rec.frames.push_back(std::move(frame));
    for (size_t c = 0; c < rec.cameras.size(); ++c)
      camera_frames[c].push_back(obs.array("observation.images." + rec.cameras[c]));
    ++rec.steps;
    if (r.success) {
      rec.success = true;
      break;
    }
    if (r.done) {
      rec.failure = fmt::format("horizon ({} steps) reached in {}", info.horizon, expert->phase());
      break;
    }
  }
  for (auto& frames : camera_frames) {
    if (frames.empty()) continue;
    const Array& first = frames.front();
    Array video = Array::uninitialized(DType::kUInt8,
                                       {static_cast<int64_t>(frames.size()), first.dim(0), first.dim(1), 3});
    uint8_t* dst = static_cast<uint8_t*>(video.raw_mutable());
    for (size_t t = 0; t < frames.size(); ++t)
      std::memcpy(dst + t * first.nbytes(), frames[t].raw(), first.nbytes());
    rec.videos.push_back(std::move(video));
  }
  return rec;
}

namespace {

struct Job {
  size_t task = 0;
  uint64_t seed = 0;
};

fs::path job_dir(const fs::path& parts, const Job& j) {
  return parts / fmt::format("task{:03d}-seed{:07d}", j.task, j.seed);
}

io::VideoEncoderOptions video_options(const DatagenOptions& o, double fps) {
  io::VideoEncoderOptions v;
  v.codec = o.codec == "h264" ? io::VideoCodec::kH264 : io::VideoCodec::kAv1;
  v.crf = static_cast<int>(o.crf);
  v.preset = o.preset;
  v.fps = static_cast<int>(std::lround(fps));
  v.num_threads = 1;  // one core per worker; also keeps the encoder's output deterministic
  return v;
}

ordered_json stats_json(const data::lerobot::FeatureStats& s) {
  ordered_json j;
  j["shape"] = s.shape;
  for (const auto& [k, v] : s.values) j["values"][k] = v;
  return j;
}
data::lerobot::FeatureStats stats_from_json(const json& j) {
  data::lerobot::FeatureStats s;
  s.shape = j.at("shape").get<Shape>();
  for (const auto& [k, v] : j.at("values").items()) s.values[k] = v.get<std::vector<double>>();
  return s;
}

// One job in a worker: record, and for a success write the numeric frames (npy per key), the
// camera mp4s and their statistics; result.json last (the job's commit marker).
void run_job(const Job& job, Env* env, const DatagenOptions& o, int64_t object_slots, const fs::path& parts) {
  const ExpertOptions expert{o.waypoint_noise, o.action_noise, job.seed};
  EpisodeRecording rec = record_episode(env, job.seed, expert, object_slots);
  const fs::path dir = job_dir(parts, job);
  fs::create_directories(dir);
  ordered_json result;
  result["success"] = rec.success;
  result["steps"] = rec.steps;
  result["failure"] = rec.failure;
  if (rec.success) {
    result["task"] = env->instruction();
    for (const char* key : kFrameKeys) {
      const Array& first = rec.frames.front().array(key);
      Shape shape = first.shape();
      shape.insert(shape.begin(), static_cast<int64_t>(rec.frames.size()));
      Array stacked = Array::uninitialized(first.dtype(), shape);
      uint8_t* dst = static_cast<uint8_t*>(stacked.raw_mutable());
      for (size_t t = 0; t < rec.frames.size(); ++t)
        std::memcpy(dst + t * first.nbytes(), rec.frames[t].array(key).raw(), first.nbytes());
      io::write_npy(dir / (std::string(key) + ".npy"), stacked);
    }
    const auto video = video_options(o, env->info().control_hz);
    for (size_t c = 0; c < rec.cameras.size(); ++c) {
      const fs::path mp4 = dir / (rec.cameras[c] + ".mp4");
      io::encode_video(mp4, rec.videos[c], video);
      result["cameras"][rec.cameras[c]] =
          stats_json(data::lerobot::camera_statistics(rec.videos[c], format_version(o.format)));
    }
  }
  io::write_file_atomically(dir / "result.json", result.dump(1) + "\n");
}

[[noreturn]] void worker_main(size_t index, const std::vector<Job>& jobs,
                              const std::vector<std::unique_ptr<Task>>& tasks, const DatagenOptions& o,
                              int64_t object_slots, const fs::path& parts) {
  int code = 0;
  try {
    EnvOptions env_options;
    env_options.cameras = o.cameras;
    env_options.image_width = static_cast<int>(o.image_width);
    env_options.image_height = static_cast<int>(o.image_height);
    env_options.randomize_colors = o.randomize_colors;
    env_options.light_jitter = o.light_jitter;
    env_options.camera_jitter = o.camera_jitter;
    env_options.mass_jitter = o.mass_jitter;
    env_options.friction_jitter = o.friction_jitter;
    std::map<size_t, std::unique_ptr<Env>> envs;
    std::ofstream progress(parts / fmt::format("progress-{}.log", index), std::ios::app);
    for (size_t i = index; i < jobs.size(); i += static_cast<size_t>(o.workers)) {
      const Job& job = jobs[i];
      auto& env = envs[job.task];
      if (!env) env = tasks[job.task]->make_env(env_options);
      run_job(job, env.get(), o, object_slots, parts);
      progress << job.task << ' ' << job.seed << '\n' << std::flush;
    }
  } catch (const std::exception& e) {
    std::ofstream err(parts / fmt::format("worker-{}.error", index));
    err << e.what() << '\n';
    code = 1;
  }
  std::fflush(nullptr);
  _exit(code);
}

int64_t count_progress_lines(const fs::path& parts, int64_t workers) {
  int64_t n = 0;
  for (int64_t k = 0; k < workers; ++k) {
    std::ifstream in(parts / fmt::format("progress-{}.log", k));
    std::string line;
    while (std::getline(in, line)) ++n;
  }
  return n;
}

// Runs one batch of jobs on the workers (fork), printing progress; throws naming a failed worker.
void run_batch(const std::vector<Job>& jobs, const std::vector<std::unique_ptr<Task>>& tasks,
               const DatagenOptions& o, int64_t object_slots, const fs::path& parts, int64_t done_before,
               int64_t total_estimate, std::chrono::steady_clock::time_point start) {
  for (int64_t k = 0; k < o.workers; ++k) fs::remove(parts / fmt::format("progress-{}.log", k));
  std::fflush(nullptr);
  std::vector<pid_t> pids;
  for (int64_t k = 0; k < o.workers; ++k) {
    const pid_t pid = fork();
    if (pid < 0) throw Error(fmt::format("datagen: fork failed ({})", std::strerror(errno)));
    if (pid == 0) worker_main(static_cast<size_t>(k), jobs, tasks, o, object_slots, parts);
    pids.push_back(pid);
  }
  const bool terminal = o.progress && ::isatty(STDERR_FILENO) != 0;
  std::vector<int> status(pids.size(), -1);
  size_t running = pids.size();
  while (running > 0) {
    for (size_t k = 0; k < pids.size(); ++k) {
      if (status[k] != -1) continue;
      int st = 0;
      if (waitpid(pids[k], &st, WNOHANG) == pids[k]) {
        status[k] = st;
        --running;
      }
    }
    if (o.progress) {
      const int64_t done = done_before + count_progress_lines(parts, o.workers);
      const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      const double eta =
          done > 0 ? elapsed / static_cast<double>(done) * static_cast<double>(total_estimate - done) : -1;
      const std::string line =
          fmt::format("[datagen] {}/{} rollouts, {:.1f}/min, ETA {}", done, total_estimate,
                      done / std::max(elapsed, 1e-9) * 60, format_duration(eta));
      std::fprintf(stderr, terminal ? "\r%s   " : "%s\n", line.c_str());
    }
    if (running > 0)
      std::this_thread::sleep_for(std::chrono::milliseconds(o.progress && !terminal ? 5000 : 300));
  }
  if (terminal) std::fprintf(stderr, "\n");
  for (size_t k = 0; k < pids.size(); ++k) {
    if (WIFEXITED(status[k]) && WEXITSTATUS(status[k]) == 0) continue;
    std::ifstream err(parts / fmt::format("worker-{}.error", k));
    std::string why((std::istreambuf_iterator<char>(err)), std::istreambuf_iterator<char>());
    if (why.empty()) {
      why = WIFSIGNALED(status[k]) ? fmt::format("killed by signal {}", WTERMSIG(status[k]))
                                   : fmt::format("exit status {}", WEXITSTATUS(status[k]));
    }
    throw Error(fmt::format("datagen: worker {} failed: {}", k, why));
  }
}

std::vector<data::lerobot::FeatureSpec> dataset_features(const TaskInfo& info,
                                                         const std::vector<std::string>& cameras,
                                                         int64_t width, int64_t height,
                                                         int64_t object_slots) {
  using data::lerobot::FeatureSpec;
  std::vector<FeatureSpec> f;
  for (const std::string& c : cameras) {
    FeatureSpec cam;
    cam.key = "observation.images." + c;
    cam.dtype = "video";
    cam.shape = {height, width, 3};
    cam.names = {"height", "width", "channels"};
    f.push_back(cam);
  }
  auto vec = [&](const std::string& key, const char* dtype, int64_t dim, std::vector<std::string> names) {
    FeatureSpec s;
    s.key = key;
    s.dtype = dtype;
    s.shape = {dim};
    s.names = std::move(names);
    f.push_back(s);
  };
  vec("observation.state", "float32", info.state_dim, info.state_names);
  std::vector<std::string> joints;
  for (int i = 0; i < info.joint_dim; ++i) joints.push_back(fmt::format("joint{}", i));
  vec("observation.joint_state", "float32", info.joint_dim, joints);
  std::vector<std::string> poses;
  for (int64_t k = 0; k < object_slots; ++k) {
    for (const char* c : {"x", "y", "z", "qw", "qx", "qy", "qz"})
      poses.push_back(fmt::format("object{}.{}", k, c));
  }
  vec("observation.privileged.object_poses", "float32", 7 * object_slots, poses);
  vec("action", "float32", info.action_dim, info.action_names);
  vec("next.reward", "float32", 1, {});
  vec("next.success", "bool", 1, {});
  return f;
}

// Writes the kept episodes of every task, in task then seed order.
void write_dataset(const fs::path& root, const std::vector<std::unique_ptr<Task>>& tasks,
                   const std::vector<std::vector<uint64_t>>& kept, const DatagenOptions& o,
                   const std::vector<std::string>& cameras, int64_t object_slots, const fs::path& parts,
                   DatagenReport* report) {
  const TaskInfo& first = tasks.front()->info();
  data::lerobot::LeRobotWriterOptions w;
  w.version = format_version(o.format);
  w.fps = first.control_hz;
  w.robot_type = first.robot_type;
  w.video = video_options(o, first.control_hz);
  ordered_json extra;
  extra["generator"] = "fluxvla datagen sim";
  extra["mujoco"] = mujoco_version();
  extra["tasks"] = ordered_json::array();
  for (size_t t = 0; t < tasks.size(); ++t) {
    extra["tasks"].push_back({{"name", tasks[t]->info().name},
                              {"suite", tasks[t]->info().suite},
                              {"seeds", kept[t]},
                              {"objects", tasks[t]->info().objects},
                              {"action_space", to_string(tasks[t]->info().action_space)}});
  }
  w.extra_info_json = extra.dump();
  auto writer = data::lerobot::LeRobotDatasetWriter::create(
      root, dataset_features(first, cameras, o.image_width, o.image_height, object_slots), w);
  for (size_t t = 0; t < tasks.size(); ++t) {
    for (const uint64_t seed : kept[t]) {
      const fs::path dir = job_dir(parts, {t, seed});
      const json result = json::parse(io::read_whole_file(dir / "result.json"));
      std::map<std::string, Array> columns;
      for (const char* key : kFrameKeys) columns[key] = io::read_npy(dir / (std::string(key) + ".npy"));
      const int64_t n = columns["action"].dim(0);
      const std::string instruction = result.at("task").get<std::string>();
      for (int64_t i = 0; i < n; ++i) {
        Sample frame;
        for (const auto& [key, column] : columns) {
          Shape shape(column.shape().begin() + 1, column.shape().end());
          frame.set(key, column.slice(i, i + 1).reshape(shape));
        }
        frame.set("task", instruction);
        if (cameras.empty())
          writer->add_frame(frame);
        else
          writer->add_frame_without_videos(frame);
      }
      if (cameras.empty()) {
        writer->save_episode();
      } else {
        std::map<std::string, data::lerobot::EncodedVideo> videos;
        for (const std::string& c : cameras)
          videos["observation.images." + c] = {dir / (c + ".mp4"),
                                               stats_from_json(result.at("cameras").at(c))};
        writer->save_episode_with_videos(videos);
      }
      report->tasks[t].frames += n;
      report->frames += n;
      ++report->episodes;
    }
  }
}

}  // namespace

DatagenReport run_datagen(const Registry& registry, const DatagenOptions& o, const fs::path& config_dir) {
  o.validate();
  const auto start = std::chrono::steady_clock::now();
  const fs::path out = o.out;
  if (fs::exists(out) && !fs::is_empty(out))
    throw InvalidArgument(
        fmt::format("datagen: '{}' exists and is not empty (choose another `out`)", out.string()));
  // Tasks: paths relative to the config's folder, else to the working directory.
  std::vector<std::unique_ptr<Task>> tasks;
  for (const std::string& t : o.tasks) {
    fs::path p = config_dir / t;
    if (!fs::exists(p)) p = t;
    if (!fs::exists(p))
      throw IoError(
          fmt::format("datagen: task config '{}' not found (also tried {})", t, (config_dir / t).string()));
    try {
      tasks.push_back(load_task(registry, p));
    } catch (Error& e) {
      e.add_context("task " + p.string());
      throw;
    }
  }
  const TaskInfo& first = tasks.front()->info();
  int64_t object_slots = 0;
  for (const auto& t : tasks) {
    const TaskInfo& i = t->info();
    object_slots = std::max<int64_t>(object_slots, static_cast<int64_t>(i.objects.size()));
    if (i.control_hz != first.control_hz || i.action_dim != first.action_dim ||
        i.state_dim != first.state_dim || i.joint_dim != first.joint_dim) {
      throw ConfigError(
          fmt::format("datagen: task '{}' ({} Hz, action {}, state {}) cannot share a dataset with '{}' "
                      "({} Hz, action {}, state {})",
                      i.name, i.control_hz, i.action_dim, i.state_dim, first.name, first.control_hz,
                      first.action_dim, first.state_dim));
    }
  }
  std::vector<std::string> cameras;
  for (const std::string& c : o.cameras ? *o.cameras : first.cameras) {
    const size_t slash = c.rfind('/');
    cameras.push_back(slash == std::string::npos ? c : c.substr(slash + 1));
  }
  const fs::path parts = out.string() + ".parts", partial = out.string() + ".partial";
  fs::remove_all(parts);
  fs::remove_all(partial);
  fs::create_directories(parts);

  DatagenReport report;
  report.workers = o.workers;
  std::vector<std::vector<uint64_t>> kept(tasks.size());
  std::vector<uint64_t> next_seed(tasks.size(), o.seed);
  const uint64_t max_attempts =
      static_cast<uint64_t>(std::ceil(static_cast<double>(o.episodes) * o.max_attempts_factor));
  for (const auto& t : tasks) report.tasks.push_back({t->info().name});
  int64_t done = 0;
  while (true) {
    // The next batch: per task, enough seeds for the missing episodes (plus a margin).
    std::vector<Job> jobs;
    for (size_t t = 0; t < tasks.size(); ++t) {
      const int64_t missing = o.episodes - static_cast<int64_t>(kept[t].size());
      if (missing <= 0) continue;
      const uint64_t tried = next_seed[t] - o.seed;
      const uint64_t want =
          std::min<uint64_t>(static_cast<uint64_t>(std::ceil(missing * 1.1)) + 1, max_attempts - tried);
      for (uint64_t k = 0; k < want; ++k) jobs.push_back({t, next_seed[t] + k});
    }
    if (jobs.empty()) break;
    int64_t estimate = done + static_cast<int64_t>(jobs.size());
    run_batch(jobs, tasks, o, object_slots, parts, done, estimate, start);
    done += static_cast<int64_t>(jobs.size());
    for (const Job& j : jobs) {
      const json result = json::parse(io::read_whole_file(job_dir(parts, j) / "result.json"));
      TaskDatagenReport& r = report.tasks[j.task];
      ++r.attempts;
      next_seed[j.task] = std::max(next_seed[j.task], j.seed + 1);
      if (result.at("success").get<bool>()) {
        ++r.successes;
        if (static_cast<int64_t>(kept[j.task].size()) < o.episodes) kept[j.task].push_back(j.seed);
      } else {
        r.failed_seeds.push_back(j.seed);
        if (o.progress)
          log_info("datagen: {} seed {} failed: {}", r.task, j.seed, result.at("failure").get<std::string>());
      }
    }
    for (size_t t = 0; t < tasks.size(); ++t) {
      std::sort(kept[t].begin(), kept[t].end());
      if (static_cast<int64_t>(kept[t].size()) < o.episodes && next_seed[t] - o.seed >= max_attempts) {
        throw Error(
            fmt::format("datagen: task '{}': only {} successful episodes in {} seeds (episodes {} x "
                        "max_attempts_factor {}); its expert fails too often ({} failures, first seeds: {})",
                        report.tasks[t].task, kept[t].size(), max_attempts, o.episodes, o.max_attempts_factor,
                        report.tasks[t].failed_seeds.size(),
                        fmt::join(report.tasks[t].failed_seeds.begin(),
                                  report.tasks[t].failed_seeds.begin() +
                                      std::min<size_t>(5, report.tasks[t].failed_seeds.size()),
                                  ", ")));
      }
    }
  }
  for (size_t t = 0; t < tasks.size(); ++t) report.tasks[t].kept_seeds = kept[t];
  write_dataset(partial, tasks, kept, o, cameras, object_slots, parts, &report);
  fs::rename(partial, out);
  fs::remove_all(parts);
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return report;
}

}  // namespace fluxvla::sim
