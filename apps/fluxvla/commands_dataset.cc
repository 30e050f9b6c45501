// `fluxvla dataset info ROOT [--json]`: a LeRobot dataset's metadata (no frame data is read).
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "commands.h"
#include "fluxvla/core/config_io.h"
#include "fluxvla/core/options.h"
#include "fluxvla/data/lerobot/aloha_hdf5.h"
#include "fluxvla/data/lerobot/convert.h"
#include "fluxvla/data/lerobot/dataset.h"
#include "fluxvla/data/lerobot/episode_index.h"
#include "fluxvla/data/lerobot/stats.h"
#include "fluxvla/data/lerobot/validate.h"
#include "fluxvla/io/npy.h"

namespace fluxvla::app {
namespace {

// "episode_2" < "episode_10": digit runs compare as numbers.
bool natural_less(const std::string& a, const std::string& b) {
  size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    if (std::isdigit(static_cast<unsigned char>(a[i])) && std::isdigit(static_cast<unsigned char>(b[j]))) {
      size_t ie = i, je = j;
      while (ie < a.size() && std::isdigit(static_cast<unsigned char>(a[ie]))) ++ie;
      while (je < b.size() && std::isdigit(static_cast<unsigned char>(b[je]))) ++je;
      const std::string na = a.substr(i, ie - i), nb = b.substr(j, je - j);
      if (na.size() != nb.size()) return na.size() < nb.size();
      if (na != nb) return na < nb;
      i = ie, j = je;
    } else {
      if (a[i] != b[j]) return a[i] < b[j];
      ++i, ++j;
    }
  }
  return a.size() - i < b.size() - j;
}

using nlohmann::ordered_json;
using namespace fluxvla::data::lerobot;

ordered_json info_json(const std::string& root) {
  const DatasetInfo info = DatasetInfo::load(root);
  const EpisodeIndex index = EpisodeIndex::load(root, info);
  const DatasetStats stats = load_stats(root, info);
  ordered_json out;
  out["root"] = root;
  out["codebase_version"] = info.codebase_version;
  out["robot_type"] = info.robot_type ? ordered_json(*info.robot_type) : ordered_json(nullptr);
  out["fps"] = info.fps;
  out["total_episodes"] = info.total_episodes;
  out["total_frames"] = info.total_frames;
  out["total_tasks"] = info.total_tasks;
  ordered_json features = ordered_json::array();
  for (const auto& f : info.features) {
    ordered_json j = {{"key", f.key}, {"dtype", f.dtype}, {"shape", f.shape}, {"names", f.names}};
    if (f.is_camera()) {
      j["layout"] = f.channels_first ? "CHW" : "HWC";
      j["height"] = f.height();
      j["width"] = f.width();
    }
    if (f.video)
      j["video"] = {{"codec", f.video->codec}, {"pix_fmt", f.video->pix_fmt}, {"fps", f.video->fps}};
    features.push_back(j);
  }
  out["features"] = features;
  out["tasks"] = index.tasks();
  ordered_json episodes = ordered_json::array();
  for (const auto& e : index.episodes()) {
    ordered_json j = {
        {"episode_index", e.episode_index},    {"length", e.length},     {"tasks", e.tasks},
        {"from_index", e.from_index},          {"to_index", e.to_index}, {"data_file", e.data_file.string()},
        {"data_row_offset", e.data_row_offset}};
    ordered_json videos = ordered_json::object();
    for (const auto& [key, seg] : e.videos) {
      videos[key] = {{"file", seg.file.string()},
                     {"from_timestamp", seg.from_timestamp_s},
                     {"to_timestamp", seg.to_timestamp_s}};
    }
    j["videos"] = videos;
    episodes.push_back(j);
  }
  out["episodes"] = episodes;
  ordered_json stats_json = ordered_json::object();
  for (const auto& [key, f] : stats) {
    ordered_json j = {{"shape", f.shape}};
    for (const auto& [name, v] : f.values) j[name] = v;
    stats_json[key] = j;
  }
  out["stats"] = stats_json;
  return out;
}

}  // namespace

void add_dataset_command(CLI::App* app) {
  auto* dataset = app->add_subcommand(
      "dataset",
      "LeRobot datasets (format v2.1 and v3.0): inspect, validate, read, convert, import from HDF5.");
  dataset->require_subcommand(1);
  struct Args {
    std::string root;
    bool json = false;
  };
  auto args = std::make_shared<Args>();
  auto* info = dataset->add_subcommand(
      "info",
      "Print a dataset's metadata: version, fps, totals, features (dtype, shape, names, camera layout),\n"
      "tasks, the episode index (frame ranges, data files, video files and offsets) and the\n"
      "statistics (v2.1: aggregated from episodes_stats.jsonl; v3.0: meta/stats.json). Reads only meta/.");
  info->add_option("root", args->root, "Dataset root (the folder holding meta/info.json)")
      ->required()
      ->check(CLI::ExistingDirectory);
  info->add_flag("--json", args->json, "Machine-readable output, every episode and statistic included");
  info->callback([args] {
    const ordered_json j = info_json(args->root);
    if (args->json) {
      std::printf("%s\n", j.dump(2).c_str());
      return;
    }
    std::printf("%s: LeRobot %s, %s, %g fps, %lld episodes, %lld frames, %lld tasks\n", args->root.c_str(),
                j["codebase_version"].get<std::string>().c_str(),
                j["robot_type"].is_null() ? "robot type unset" : j["robot_type"].get<std::string>().c_str(),
                j["fps"].get<double>(), static_cast<long long>(j["total_episodes"].get<int64_t>()),
                static_cast<long long>(j["total_frames"].get<int64_t>()),
                static_cast<long long>(j["total_tasks"].get<int64_t>()));
    std::printf("features:\n");
    for (const auto& f : j["features"]) {
      std::string extra;
      if (f.contains("layout")) extra = " " + f["layout"].get<std::string>();
      if (f.contains("video")) extra += " " + f["video"]["codec"].get<std::string>();
      std::printf("  %-34s %-8s %s%s\n", f["key"].get<std::string>().c_str(),
                  f["dtype"].get<std::string>().c_str(), f["shape"].dump().c_str(), extra.c_str());
    }
    const auto& episodes = j["episodes"];
    if (!episodes.empty()) {
      int64_t lo = INT64_MAX, hi = 0, sum = 0;
      for (const auto& e : episodes) {
        const int64_t n = e["length"].get<int64_t>();
        lo = std::min(lo, n);
        hi = std::max(hi, n);
        sum += n;
      }
      std::printf("episode length: min %lld, mean %.1f, max %lld\n", static_cast<long long>(lo),
                  static_cast<double>(sum) / static_cast<double>(episodes.size()),
                  static_cast<long long>(hi));
    }
    std::printf("tasks:\n");
    for (size_t t = 0; t < j["tasks"].size() && t < 20; ++t)
      std::printf("  %zu: %s\n", t, j["tasks"][t].get<std::string>().c_str());
    std::printf("statistics: ");
    for (const auto& [key, v] : j["stats"].items()) std::printf("%s ", key.c_str());
    std::printf("\n");
  });

  struct FrameArgs {
    std::string root;
    int64_t episode = -1;
    std::vector<int64_t> frames;
    int64_t index = -1;
    std::vector<std::string> keys;
    std::string save_dir;
    double tolerance_s = 1e-4;
  };
  auto frame_args = std::make_shared<FrameArgs>();
  struct ToolArgs {
    std::string root;
    std::string out;
    std::string to;
    bool json = false;
    bool recompute = false;
    double tolerance_s = 1e-4;
  };
  auto tool_args = std::make_shared<ToolArgs>();
  auto* validate = dataset->add_subcommand(
      "validate",
      "Check every metadata file, data file (columns, rows, provenance, 1/fps timestamps) and video\n"
      "(present, size, a frame within --tolerance-s of every timestamp) and report every problem.\n"
      "Exit status 1 when there is any.");
  validate->add_option("root", tool_args->root, "Dataset root")->required()->check(CLI::ExistingDirectory);
  validate->add_flag("--json", tool_args->json, "Machine-readable report");
  validate->add_option("--tolerance-s", tool_args->tolerance_s, "Timestamp tolerance in seconds")
      ->capture_default_str();
  validate->callback([tool_args] {
    const ValidationReport report = validate_dataset(tool_args->root, tool_args->tolerance_s);
    if (tool_args->json) {
      ordered_json j = {{"ok", report.ok()},
                        {"episodes_checked", report.episodes_checked},
                        {"frames_checked", report.frames_checked},
                        {"videos_checked", report.videos_checked},
                        {"problems", ordered_json::array()}};
      for (const auto& p : report.problems) j["problems"].push_back({{"where", p.where}, {"what", p.what}});
      std::printf("%s\n", j.dump(2).c_str());
    } else {
      for (const auto& p : report.problems) std::printf("problem: %s: %s\n", p.where.c_str(), p.what.c_str());
      std::printf("%s: %s (%lld episodes, %lld frames, %lld videos checked; %zu problems)\n",
                  tool_args->root.c_str(), report.ok() ? "valid" : "INVALID",
                  static_cast<long long>(report.episodes_checked),
                  static_cast<long long>(report.frames_checked),
                  static_cast<long long>(report.videos_checked), report.problems.size());
    }
    if (!report.ok())
      throw FormatError(fmt::format("{} problems found in {}", report.problems.size(), tool_args->root));
  });

  auto* stats = dataset->add_subcommand(
      "stats",
      "Print the stored statistics; with --recompute, recompute every numeric feature's statistics\n"
      "from the data (exact, per episode then pooled) and print the largest difference per statistic.\n"
      "Timestamps are not checked (statistics do not depend on them).");
  stats->add_option("root", tool_args->root, "Dataset root")->required()->check(CLI::ExistingDirectory);
  stats->add_flag("--recompute", tool_args->recompute, "Recompute from the data and compare");
  stats->add_flag("--json", tool_args->json, "Machine-readable output");
  stats->callback([tool_args] {
    // Statistics do not depend on timestamps: a dataset whose timestamps are off (wall-clock
    // recordings) still gets them.
    LeRobotDatasetOptions options;
    options.check_timestamps = false;
    auto ds = LeRobotDataset::open(tool_args->root, options);
    ordered_json out = ordered_json::object();
    const DatasetStats recomputed = tool_args->recompute ? recompute_stats(*ds) : DatasetStats{};
    for (const auto& [key, f] : ds->stats()) {
      ordered_json j = {{"shape", f.shape}};
      for (const auto& [name, v] : f.values) j[name] = v;
      const auto r = recomputed.find(key);
      if (r != recomputed.end()) {
        ordered_json diff = ordered_json::object();
        for (const auto& [name, v] : f.values) {
          if (!r->second.has(name)) continue;
          const auto& w = r->second.get(name);
          double d = 0;
          for (size_t i = 0; i < std::min(v.size(), w.size()); ++i) d = std::max(d, std::abs(v[i] - w[i]));
          diff[name] = d;
        }
        j["max_abs_diff_vs_recomputed"] = diff;
      }
      out[key] = j;
    }
    if (tool_args->json) {
      std::printf("%s\n", out.dump(2).c_str());
      return;
    }
    for (const auto& [key, j] : out.items()) {
      std::printf("%s %s\n", key.c_str(), j["shape"].dump().c_str());
      for (const auto& [name, v] : j.items()) {
        if (name == "shape") continue;
        std::string text = v.dump();
        if (text.size() > 100) text = text.substr(0, 97) + "...";
        std::printf("  %-28s %s\n", name.c_str(), text.c_str());
      }
    }
  });

  auto* convert = dataset->add_subcommand(
      "convert",
      "Convert between LeRobot v2.1 and v3.0. v2.1 -> v3.0 copies data files and videos byte for byte\n"
      "(one episode per v3.0 file) and carries tasks and statistics over; v3.0 -> v2.1 needs one\n"
      "episode per file (packed files are refused).");
  convert->add_option("root", tool_args->root, "Source dataset root")
      ->required()
      ->check(CLI::ExistingDirectory);
  convert->add_option("out", tool_args->out, "New dataset root (must not exist or be empty)")->required();
  convert->add_option("--to", tool_args->to, "Target version: v3.0 | v2.1")
      ->required()
      ->check(CLI::IsMember({"v3.0", "v2.1"}));
  convert->callback([tool_args] {
    convert_dataset(tool_args->root, tool_args->out,
                    tool_args->to == "v3.0" ? FormatVersion::kV30 : FormatVersion::kV21);
    std::printf("converted %s -> %s (%s)\n", tool_args->root.c_str(), tool_args->out.c_str(),
                tool_args->to.c_str());
  });

  struct Hdf5Args {
    std::string out;
    std::vector<std::string> inputs;
    std::string mapping;
    std::string task;
    std::string to = "v3.0";
    double fps = 0;
  };
  auto hdf5_args = std::make_shared<Hdf5Args>();
  auto* from_hdf5 = dataset->add_subcommand(
      "from-hdf5",
      "Convert ALOHA-style HDF5 episodes (/observations/qpos, /action, /observations/images/<cam>,\n"
      "raw or JPEG-compressed) into a LeRobot dataset. INPUT is episode files or folders of *.hdf5\n"
      "(taken in natural order: episode_2 before episode_10). --mapping YAML overrides the field\n"
      "mapping and records embodiment conventions (see docs/data_lerobot.md).");
  from_hdf5->add_option("out", hdf5_args->out, "New dataset root (must not exist or be empty)")->required();
  from_hdf5->add_option("inputs", hdf5_args->inputs, "Episode files or folders")
      ->required()
      ->check(CLI::ExistingPath);
  from_hdf5
      ->add_option("--mapping", hdf5_args->mapping,
                   "Mapping YAML (keys: state, action, velocity, effort, ee_pose, "
                   "images_group, cameras, task, fps, robot_type, joint_names, arm_order, gripper)")
      ->check(CLI::ExistingFile);
  from_hdf5->add_option("--task", hdf5_args->task, "Instruction for every frame (overrides the mapping's)");
  from_hdf5->add_option("--fps", hdf5_args->fps, "Recording rate (overrides the mapping's; default 50)");
  from_hdf5->add_option("--to", hdf5_args->to, "Dataset version: v3.0 | v2.1")
      ->capture_default_str()
      ->check(CLI::IsMember({"v3.0", "v2.1"}));
  from_hdf5->callback([hdf5_args] {
    AlohaHdf5Mapping mapping;
    if (!hdf5_args->mapping.empty()) {
      if (!hdf5_args->task.empty()) {
        // The mapping's required `task` may come from the command line instead.
        ConfigValue config = load_yaml_file(hdf5_args->mapping);
        config.set("task", ConfigValue::string(hdf5_args->task));
        mapping = parse_options<AlohaHdf5Mapping>(config, hdf5_args->mapping, ParseContext{});
      } else {
        mapping = load_aloha_mapping(hdf5_args->mapping);
      }
    }
    if (!hdf5_args->task.empty()) mapping.task = hdf5_args->task;
    if (hdf5_args->fps > 0) mapping.fps = hdf5_args->fps;
    std::vector<std::filesystem::path> files;
    for (const auto& input : hdf5_args->inputs) {
      if (std::filesystem::is_directory(input)) {
        std::vector<std::filesystem::path> found;
        for (const auto& entry : std::filesystem::directory_iterator(input)) {
          if (entry.path().extension() == ".hdf5" || entry.path().extension() == ".h5")
            found.push_back(entry.path());
        }
        std::sort(found.begin(), found.end(), [](const auto& a, const auto& b) {
          return natural_less(a.filename().string(), b.filename().string());
        });
        files.insert(files.end(), found.begin(), found.end());
      } else {
        files.emplace_back(input);
      }
    }
    LeRobotWriterOptions options;
    options.version = hdf5_args->to == "v2.1" ? FormatVersion::kV21 : FormatVersion::kV30;
    convert_aloha_hdf5(files, hdf5_args->out, mapping, options);
    std::printf("converted %zu episodes -> %s (%s)\n", files.size(), hdf5_args->out.c_str(),
                hdf5_args->to.c_str());
  });

  auto* get = dataset->add_subcommand(
      "frames",
      "Read frames: either --index I (a global frame index) or --episode E --frames 0,5,9. Prints each\n"
      "key's dtype and shape; --save-dir writes every array as\n"
      "<key>.npy. Video features are decoded at from_timestamp + timestamp within --tolerance-s.");
  get->add_option("root", frame_args->root, "Dataset root")->required()->check(CLI::ExistingDirectory);
  get->add_option("--index", frame_args->index, "Global frame index");
  get->add_option("--episode", frame_args->episode, "Episode index (with --frames)");
  get->add_option("--frames", frame_args->frames, "Frame indices within the episode")->delimiter(',');
  get->add_option("--keys", frame_args->keys, "Features to read (default: all but image columns, plus task)")
      ->delimiter(',');
  get->add_option("--save-dir", frame_args->save_dir, "Write each array to DIR/<key>.npy");
  get->add_option("--tolerance-s", frame_args->tolerance_s, "Timestamp tolerance in seconds")
      ->capture_default_str();
  get->callback([frame_args] {
    LeRobotDatasetOptions options;
    options.tolerance_s = frame_args->tolerance_s;
    auto ds = LeRobotDataset::open(frame_args->root, options);
    Sample sample;
    if (frame_args->index >= 0) {
      sample = ds->frame(frame_args->index, frame_args->keys);
    } else {
      if (frame_args->episode < 0 || frame_args->frames.empty()) {
        throw InvalidArgument("give --index, or --episode with --frames");
      }
      sample = ds->frames(frame_args->episode, frame_args->frames, frame_args->keys);
    }
    std::fputs(sample.describe().c_str(), stdout);
    if (!frame_args->save_dir.empty()) {
      std::filesystem::create_directories(frame_args->save_dir);
      for (const auto& [key, value] : sample) {
        if (const auto* a = std::get_if<Array>(&value)) {
          io::write_npy(std::filesystem::path(frame_args->save_dir) / (key + ".npy"), *a);
        }
      }
    }
  });
}

}  // namespace fluxvla::app
