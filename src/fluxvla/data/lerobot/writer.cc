#include "fluxvla/data/lerobot/writer.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <nlohmann/json.hpp>
#include <tuple>

#include "fluxvla/core/error.h"
#include "fluxvla/core/logging.h"
#include "fluxvla/core/version.h"
#include "fluxvla/io/atomic_file_writer.h"
#include "fluxvla/io/parquet/reader.h"
#include "fluxvla/io/parquet/writer.h"
#include "fluxvla/io/png.h"
#include "fluxvla/io/video_concat.h"
#include "fluxvla/io/video_encoder.h"
#include "fluxvla/io/video_probe.h"

namespace fluxvla::data::lerobot {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::ordered_json;
using io::parquet::ColumnInput;
using io::parquet::ColumnSpec;

void write_text(const fs::path& path, const std::string& text) {
  fs::create_directories(path.parent_path());
  io::AtomicFileWriter out(path);
  out.write(text);
  out.commit();
}

double quantile_of(std::vector<double>* v, double q) {
  // numpy's default (linear interpolation between the order statistics around q * (n - 1)).
  const double pos = q * static_cast<double>(v->size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(pos));
  const size_t hi = std::min(lo + 1, v->size() - 1);
  std::nth_element(v->begin(), v->begin() + lo, v->end());
  const double a = (*v)[lo];
  double b = a;
  if (hi != lo) b = *std::min_element(v->begin() + lo + 1, v->end());
  return a + (b - a) * (pos - static_cast<double>(lo));
}

// LeRobot's frame sample for image statistics: evenly spaced indices.
std::vector<int64_t> sample_indices(int64_t n) {
  int64_t num = n;
  if (n >= 100)
    num = std::max<int64_t>(100, std::min<int64_t>(static_cast<int64_t>(std::pow(n, 0.75)), 10000));
  std::vector<int64_t> out;
  for (int64_t i = 0; i < num; ++i) {
    out.push_back(
        num == 1 ? 0 : static_cast<int64_t>(std::llround(static_cast<double>(i) * (n - 1) / (num - 1))));
  }
  return out;
}

// Values laid out in `shape` as nested JSON lists (row-major).
json nest_values(const std::vector<double>& v, const Shape& shape, size_t depth, size_t* pos) {
  if (depth == shape.size()) return v[(*pos)++];
  json out = json::array();
  for (int64_t i = 0; i < shape[depth]; ++i) out.push_back(nest_values(v, shape, depth + 1, pos));
  return out;
}

// Statistics as LeRobot stores them: count as [N]; multi-dimensional statistics (images
// [3, 1, 1], 2-D features) as nested lists, vectors flat.
json stats_json(const FeatureStats& f) {
  json out = json::object();
  for (const auto& [name, v] : f.values) {
    if (name == "count") {
      out[name] = json::array({static_cast<int64_t>(v[0])});
    } else if (f.shape.size() >= 2 && static_cast<int64_t>(v.size()) == shape_numel(f.shape)) {
      size_t pos = 0;
      out[name] = nest_values(v, f.shape, 0, &pos);
    } else {
      out[name] = v;
    }
  }
  return out;
}

// The statistics LeRobot computes, in the order the episode table lists their columns.
constexpr const char* kStatOrder[] = {"min", "max", "mean", "std", "count",
                                      "q01", "q10", "q50",  "q90", "q99"};

constexpr double kBytesPerMb = 1024.0 * 1024.0;  // LeRobot's get_file_size_in_mb

// The files one save_episode() replaces or creates, for rollback: before a file is replaced a
// hard link to its old content (a copy where links are unsupported) is kept in the staging
// folder. Unless commit() was called, the destructor renames the old content back and removes
// created files; it always removes its staging files (and the folder, once empty).
class FileTransaction {
 public:
  explicit FileTransaction(fs::path staging_dir) : dir_(std::move(staging_dir)) {}
  FileTransaction(const FileTransaction&) = delete;
  FileTransaction& operator=(const FileTransaction&) = delete;
  ~FileTransaction() {
    std::error_code ec;
    if (!committed_) {
      for (auto it = backups_.rbegin(); it != backups_.rend(); ++it) {
        fs::rename(it->second, it->first, ec);
        if (ec)
          log_warn("dataset writer: cannot restore {} from {}: {}", it->first.string(), it->second.string(),
                   ec.message());
      }
      for (const fs::path& p : created_) fs::remove(p, ec);
    } else {
      for (const auto& [file, backup] : backups_) fs::remove(backup, ec);
    }
    for (const fs::path& p : temps_) fs::remove(p, ec);
    fs::remove(dir_, ec);  // fails (harmlessly) while anything else is in it
  }
  // A path in the staging folder, removed at the end.
  fs::path temp(const std::string& name) {
    fs::create_directories(dir_);
    temps_.push_back(dir_ / name);
    fs::remove(temps_.back());
    return temps_.back();
  }
  void will_replace(const fs::path& file) {
    fs::create_directories(dir_);
    const fs::path backup = dir_ / fmt::format("backup-{}-{}", backups_.size(), file.filename().string());
    fs::remove(backup);
    std::error_code ec;
    fs::create_hard_link(file, backup, ec);
    if (ec) fs::copy_file(file, backup, fs::copy_options::overwrite_existing);
    backups_.emplace_back(file, backup);
  }
  void will_create(const fs::path& file) { created_.push_back(file); }
  void commit() { committed_ = true; }

 private:
  fs::path dir_;
  std::vector<std::pair<fs::path, fs::path>> backups_;  // (file, old content)
  std::vector<fs::path> created_, temps_;
  bool committed_ = false;
};

ColumnSpec column_spec(const FeatureSpec& f) {
  ColumnSpec c;
  c.name = f.key;
  if (f.is_image()) {
    c.kind = ColumnSpec::Kind::kImage;
    return c;
  }
  if (f.dtype == "string") {
    c.kind = ColumnSpec::Kind::kString;
    return c;
  }
  c.dtype = *f.numeric_dtype();
  if (f.shape == Shape{1}) {
    c.kind = ColumnSpec::Kind::kScalar;
  } else {
    c.kind = ColumnSpec::Kind::kList;
    c.list_length = f.shape[0];
    if (f.shape.size() >= 2) c.list_shape.assign(f.shape.begin(), f.shape.end());
  }
  return c;
}

FeatureSpec default_feature(const std::string& key) {
  FeatureSpec f;
  f.key = key;
  f.dtype = key == "timestamp" ? "float32" : "int64";
  f.shape = {1};
  return f;
}

json feature_json(const FeatureSpec& f, double fps, const io::VideoEncoderOptions& video) {
  json j;
  j["dtype"] = f.dtype;
  j["shape"] = f.shape;
  j["names"] = f.names.empty() ? json(nullptr) : json(f.names);
  if (f.is_camera()) j["names"] = {"height", "width", "channels"};
  if (f.is_video()) {
    j["info"] = {{"video.height", f.shape[0]},
                 {"video.width", f.shape[1]},
                 {"video.codec", video.codec == io::VideoCodec::kAv1 ? "av1" : "h264"},
                 {"video.pix_fmt", "yuv420p"},
                 {"video.is_depth_map", false},
                 {"video.fps", fps},
                 {"video.channels", 3},
                 {"has_audio", false}};
  }
  return j;
}

}  // namespace

FeatureStats compute_feature_stats(const std::vector<double>& values, int64_t rows, int64_t dim,
                                   bool quantiles) {
  FeatureStats f;
  f.shape = {dim};
  std::vector<double> lo(dim, INFINITY), hi(dim, -INFINITY), mean(dim, 0.0), std_dev(dim, 0.0);
  for (int64_t r = 0; r < rows; ++r) {
    for (int64_t d = 0; d < dim; ++d) {
      const double x = values[r * dim + d];
      lo[d] = std::min(lo[d], x);
      hi[d] = std::max(hi[d], x);
      mean[d] += x;
    }
  }
  for (int64_t d = 0; d < dim; ++d) mean[d] /= static_cast<double>(rows);
  for (int64_t r = 0; r < rows; ++r) {
    for (int64_t d = 0; d < dim; ++d)
      std_dev[d] += (values[r * dim + d] - mean[d]) * (values[r * dim + d] - mean[d]);
  }
  for (int64_t d = 0; d < dim; ++d) std_dev[d] = std::sqrt(std_dev[d] / static_cast<double>(rows));
  f.values = {
      {"min", lo}, {"max", hi}, {"mean", mean}, {"std", std_dev}, {"count", {static_cast<double>(rows)}}};
  if (quantiles) {
    const std::pair<const char*, double> qs[] = {
        {"q01", 0.01}, {"q10", 0.10}, {"q50", 0.50}, {"q90", 0.90}, {"q99", 0.99}};
    std::vector<double> column(rows);
    for (const auto& [name, q] : qs) {
      std::vector<double> out(dim);
      for (int64_t d = 0; d < dim; ++d) {
        for (int64_t r = 0; r < rows; ++r) column[r] = values[r * dim + d];
        out[d] = quantile_of(&column, q);
      }
      f.values[name] = out;
    }
  }
  return f;
}

std::unique_ptr<LeRobotDatasetWriter> LeRobotDatasetWriter::create(const fs::path& root,
                                                                   std::vector<FeatureSpec> features,
                                                                   LeRobotWriterOptions options) {
  if (fs::exists(root) && !(fs::is_directory(root) && fs::is_empty(root))) {
    throw InvalidArgument(fmt::format(
        "{}: exists and is not an empty folder; a new dataset needs a fresh root", root.string()));
  }
  if (!options.extra_info_json.empty() && !json::accept(options.extra_info_json)) {
    throw InvalidArgument("dataset writer: extra_info_json is not valid JSON");
  }
  if (options.fps <= 0)
    throw InvalidArgument(fmt::format("dataset writer: fps must be > 0, got {}", options.fps));
  if (options.chunks_size <= 0 || options.row_group_size <= 0) {
    throw InvalidArgument("dataset writer: chunks_size and row_group_size must be > 0");
  }
  if (!(options.data_files_size_in_mb > 0) || !(options.video_files_size_in_mb > 0)) {
    throw InvalidArgument(
        fmt::format("dataset writer: data_files_size_in_mb = {} and video_files_size_in_mb = {} must be > 0",
                    options.data_files_size_in_mb, options.video_files_size_in_mb));
  }
  std::unique_ptr<LeRobotDatasetWriter> w(new LeRobotDatasetWriter());
  w->root_ = root;
  w->options_ = options;
  w->options_.video.fps = static_cast<int>(std::lround(options.fps));
  DatasetInfo& info = w->info_;
  info.version = options.version;
  info.codebase_version = options.version == FormatVersion::kV21 ? "v2.1" : "v3.0";
  info.robot_type = options.robot_type;
  info.fps = options.fps;
  info.chunks_size = options.chunks_size;
  if (options.version == FormatVersion::kV21) {
    info.data_path = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet";
    info.video_path = "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4";
  } else {
    info.data_path = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet";
    info.video_path = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4";
  }
  for (const FeatureSpec& f : features) {
    if (is_default_feature(f.key)) {
      throw InvalidArgument(
          fmt::format("dataset writer: '{}' is a default feature the writer fills in", f.key));
    }
    if (f.key == "task")
      throw InvalidArgument("dataset writer: 'task' is given per frame, not declared as a feature");
    if (f.is_camera()) {
      if (f.shape.size() != 3 || f.shape[2] != 3) {
        throw InvalidArgument(fmt::format("dataset writer: camera '{}' needs shape [H, W, 3], got {}", f.key,
                                          shape_to_string(f.shape)));
      }
    } else if (f.dtype == "string") {
      if (f.shape != Shape{1})
        throw InvalidArgument(fmt::format("dataset writer: string feature '{}' needs shape [1]", f.key));
    } else {
      const auto dtype = f.numeric_dtype();
      if (!dtype || *dtype == DType::kBFloat16 || f.dtype == "uint16" || f.dtype == "uint32" ||
          f.dtype == "uint64") {
        throw InvalidArgument(
            fmt::format("dataset writer: feature '{}': dtype '{}' is not supported", f.key, f.dtype));
      }
      const bool positive = std::all_of(f.shape.begin(), f.shape.end(), [](int64_t d) { return d > 0; });
      if (f.shape.empty() || f.shape.size() > 5 || !positive) {
        throw InvalidArgument(fmt::format(
            "dataset writer: feature '{}' needs shape [1], [D] or up to 5 positive dimensions, got {}", f.key,
            shape_to_string(f.shape)));
      }
    }
    FeatureSpec copy = f;
    if (copy.is_video()) {
      io::VideoEncoderOptions v = w->options_.video;
      copy.video = VideoFeatureInfo{static_cast<int>(f.shape[0]),
                                    static_cast<int>(f.shape[1]),
                                    3,
                                    v.codec == io::VideoCodec::kAv1 ? "av1" : "h264",
                                    "yuv420p",
                                    options.fps};
    }
    w->user_features_.push_back(copy);
    info.features.push_back(copy);
  }
  for (const char* d : kDefaultFeatureKeys) info.features.push_back(default_feature(d));
  if (info.video_keys().empty()) info.video_path.reset();
  w->columns_.resize(w->user_features_.size());
  w->string_columns_.resize(w->user_features_.size());
  fs::create_directories(root / "meta");
  w->write_metadata();  // an empty but valid dataset
  return w;
}

std::unique_ptr<LeRobotDatasetWriter> LeRobotDatasetWriter::create_for_import(
    const fs::path& root, std::vector<FeatureSpec> features, LeRobotWriterOptions options) {
  std::vector<FeatureSpec> user;
  for (const auto& f : features) {
    if (!is_default_feature(f.key)) {
      user.push_back(f);
    }
  }
  auto w = create(root, user, options);
  // Keep the source's feature order and video info exactly.
  w->info_.features = std::move(features);
  w->user_features_.clear();
  for (const auto& f : w->info_.features) {
    if (!is_default_feature(f.key)) {
      w->user_features_.push_back(f);
    }
  }
  w->columns_.assign(w->user_features_.size(), {});
  w->string_columns_.assign(w->user_features_.size(), {});
  w->write_metadata();
  return w;
}

void LeRobotDatasetWriter::import_tasks(const std::vector<std::string>& tasks) {
  tasks_ = tasks;
  write_metadata();
}

int64_t LeRobotDatasetWriter::import_episode(const fs::path& data_file,
                                             const std::map<std::string, fs::path>& videos, int64_t length,
                                             const std::vector<std::string>& episode_tasks,
                                             const DatasetStats& stats) {
  const int64_t ep = static_cast<int64_t>(episodes_.size());
  const bool v21 = options_.version == FormatVersion::kV21;
  Episode e;
  e.episode_index = ep;
  e.length = length;
  e.tasks = episode_tasks;
  e.from_index = episodes_.empty() ? 0 : episodes_.back().to_index;
  e.to_index = e.from_index + length;
  EpisodeFiles files;
  // Byte-for-byte copies: each imported episode gets files of its own (the copied files keep
  // their source's schema, so later episodes must not be appended to them).
  FileCursor data_next = v21 ? FileCursor{} : next_file(data_cursor_);
  data_next.committed = -1;
  std::map<std::string, FileCursor> video_next = video_cursors_;
  const std::map<std::string, int64_t> ints =
      v21 ? path_fields(ep)
          : std::map<std::string, int64_t>{{"chunk_index", data_next.chunk}, {"file_index", data_next.file}};
  e.data_file = expand_template(info_.data_path, {}, ints, "data_path");
  files.data_chunk = data_next.chunk;
  files.data_file = data_next.file;
  FileTransaction tx(root_ / ".staging");
  auto copy = [&](const fs::path& from, const fs::path& to) {
    fs::create_directories((root_ / to).parent_path());
    const fs::path tmp = io::temp_path_for(root_ / to);
    fs::copy_file(from, tmp, fs::copy_options::overwrite_existing);
    tx.will_create(root_ / to);
    io::publish_file_atomically(tmp, root_ / to);
  };
  copy(data_file, e.data_file);
  for (const auto& key : info_.video_keys()) {
    const auto it = videos.find(key);
    if (it == videos.end())
      throw InvalidArgument(fmt::format("import_episode {}: no video for camera '{}'", ep, key));
    std::map<std::string, int64_t> vints = path_fields(ep);
    if (!v21) {
      FileCursor& c = video_next[key];
      c = next_file(c);
      c.committed = -1;
      vints = {{"chunk_index", c.chunk}, {"file_index", c.file}};
      files.videos[key] = {c.chunk, c.file};
    }
    CameraSegment seg;
    seg.file = expand_template(*info_.video_path, {{"video_key", key}}, vints, "video_path");
    seg.to_timestamp_s = static_cast<double>(length) / options_.fps;
    copy(it->second, seg.file);
    e.videos[key] = seg;
  }
  commit_episode(std::move(e), std::move(files), stats, tasks_);
  data_cursor_ = data_next;
  video_cursors_ = video_next;
  tx.commit();
  return ep;
}

std::map<std::string, int64_t> LeRobotDatasetWriter::path_fields(int64_t ep) const {
  // v2.1 only: one file per episode, named by it.
  return {{"episode_chunk", ep / options_.chunks_size}, {"episode_index", ep}};
}

LeRobotDatasetWriter::FileCursor LeRobotDatasetWriter::next_file(const FileCursor& c) const {
  FileCursor next;
  if (c.file < 0) return next.file = 0, next;
  next.chunk = c.chunk;
  next.file = c.file + 1;
  if (next.file >= options_.chunks_size) next.chunk += 1, next.file = 0;
  return next;
}

void LeRobotDatasetWriter::step(const std::string& name) const {
  if (options_.test_step_hook) options_.test_step_hook(name);
}

void LeRobotDatasetWriter::commit_episode(Episode episode, EpisodeFiles files, DatasetStats stats,
                                          std::vector<std::string> tasks) {
  std::vector<std::string> old_tasks = std::move(tasks_);
  tasks_ = std::move(tasks);
  episodes_.push_back(std::move(episode));
  episode_files_.push_back(std::move(files));
  episode_stats_.push_back(std::move(stats));
  try {
    write_metadata(/*with_steps=*/true);
  } catch (...) {
    episodes_.pop_back();
    episode_files_.pop_back();
    episode_stats_.pop_back();
    tasks_ = std::move(old_tasks);
    // Best effort: the tables and stats.json may already describe the failed episode (harmless
    // while info.json does not count it, but stats.json would be off); write the old state back.
    try {
      write_metadata();
    } catch (const std::exception& e) {
      log_warn("dataset writer: rewriting the metadata of {} after a failed save: {}", root_.string(),
               e.what());
    }
    throw;
  }
}

LeRobotDatasetWriter::~LeRobotDatasetWriter() = default;

void LeRobotDatasetWriter::add_frame(const Sample& frame) { add_frame_impl(frame, true); }

void LeRobotDatasetWriter::add_frame_without_videos(const Sample& frame) { add_frame_impl(frame, false); }

void LeRobotDatasetWriter::add_frame_impl(const Sample& frame, bool with_videos) {
  if (frames_ > 0 && frames_without_videos_ == with_videos) {
    throw InvalidArgument(fmt::format("add_frame{}: the buffered episode was started with add_frame{}",
                                      with_videos ? "" : "_without_videos",
                                      with_videos ? "_without_videos" : ""));
  }
  // Validate everything before touching the buffer.
  for (const FeatureSpec& f : user_features_) {
    if (!with_videos && f.is_video()) continue;
    if (!frame.contains(f.key)) throw InvalidArgument(fmt::format("add_frame: missing feature '{}'", f.key));
    if (f.dtype == "string") {
      frame.string(f.key);
      continue;
    }
    const Array& a = frame.array(f.key);
    const DType want = f.is_camera() ? DType::kUInt8 : *f.numeric_dtype();
    const bool shape_ok = a.shape() == f.shape || (f.shape == Shape{1} && a.ndim() == 0);
    if (a.dtype() != want || !shape_ok) {
      throw InvalidArgument(fmt::format("add_frame: feature '{}' expects {}{}, got {}", f.key,
                                        dtype_name(want), shape_to_string(f.shape), a.describe()));
    }
  }
  if (!frame.contains("task"))
    throw InvalidArgument("add_frame: missing 'task' (the frame's language instruction)");
  frame.string("task");
  for (size_t i = 0; i < user_features_.size(); ++i) {
    const FeatureSpec& f = user_features_[i];
    if (!with_videos && f.is_video()) continue;
    if (f.dtype == "string") {
      string_columns_[i].push_back(frame.string(f.key));
      continue;
    }
    const Array& a = frame.array(f.key);
    const uint8_t* p = static_cast<const uint8_t*>(a.raw());
    columns_[i].insert(columns_[i].end(), p, p + a.nbytes());
  }
  frame_tasks_.push_back(frame.string("task"));
  frames_without_videos_ = !with_videos;
  ++frames_;
}

void LeRobotDatasetWriter::clear_episode() {
  for (auto& c : columns_) c.clear();
  for (auto& c : string_columns_) c.clear();
  frame_tasks_.clear();
  frames_ = 0;
  frames_without_videos_ = false;
}

namespace {

// The columns of one Parquet file as they are assembled: specs[i] describes inputs[i].
struct ColumnSet {
  std::vector<ColumnSpec> specs;
  std::vector<ColumnInput> inputs;
  void add(ColumnSpec spec, ColumnInput input) {
    specs.push_back(std::move(spec));
    inputs.push_back(std::move(input));
  }
};

template <typename T>
ColumnInput values_input(const std::vector<T>& values) {
  ColumnInput in;
  in.values = Array::from_vector(values, {static_cast<int64_t>(values.size())});
  return in;
}

// An episode's tasks: the dataset's task table extended by the tasks it meets first in this
// episode, each frame's index into that table, and the episode's distinct tasks in order.
struct EpisodeTasks {
  std::vector<std::string> table;
  std::vector<int64_t> task_index;
  std::vector<std::string> episode_tasks;
};

EpisodeTasks assign_tasks(std::vector<std::string> table, const std::vector<std::string>& frame_tasks) {
  EpisodeTasks out;
  out.table = std::move(table);
  out.task_index.resize(frame_tasks.size());
  for (size_t r = 0; r < frame_tasks.size(); ++r) {
    auto it = std::find(out.table.begin(), out.table.end(), frame_tasks[r]);
    if (it == out.table.end()) it = out.table.insert(out.table.end(), frame_tasks[r]);
    out.task_index[r] = it - out.table.begin();
    if (std::find(out.episode_tasks.begin(), out.episode_tasks.end(), frame_tasks[r]) ==
        out.episode_tasks.end()) {
      out.episode_tasks.push_back(frame_tasks[r]);
    }
  }
  return out;
}

// Each frame of an image feature as a PNG file in the {bytes, path} struct, as HF datasets stores
// images.
ColumnInput png_column(const FeatureSpec& f, const std::vector<uint8_t>& frames, int64_t n) {
  ColumnInput in;
  const size_t frame_bytes = frames.size() / static_cast<size_t>(n);
  for (int64_t r = 0; r < n; ++r) {
    const Array img = Array::borrow_readonly(frames.data() + r * frame_bytes, DType::kUInt8, f.shape);
    in.strings.push_back(io::encode_png(img));
    in.paths.push_back(fmt::format("frame_{:06d}.png", r));
  }
  return in;
}

// A numeric feature's n values as [n] or [n, shape...], and their statistics in *stats (per
// element, in the feature's shape when that is 2-D or more).
ColumnInput numeric_column(const FeatureSpec& f, const std::vector<uint8_t>& bytes, int64_t n, bool quantiles,
                           FeatureStats* stats) {
  ColumnInput in;
  const DType dtype = *f.numeric_dtype();
  Shape shape{n};
  if (f.shape != Shape{1}) shape.insert(shape.end(), f.shape.begin(), f.shape.end());
  in.values = Array::zeros(dtype, shape);
  std::memcpy(in.values.raw_mutable(), bytes.data(), bytes.size());
  const int64_t dim = shape_numel(f.shape);
  std::vector<double> values(n * dim);
  for (int64_t k = 0; k < n * dim; ++k) values[k] = in.values.value_as_double(k);
  *stats = compute_feature_stats(values, n, dim, quantiles);
  if (f.shape.size() >= 2) stats->shape = f.shape;
  return in;
}

// The data file's columns of the user features, in feature order (video cameras are stored as
// mp4s instead), and the statistics of each numeric one.
ColumnSet user_columns(const std::vector<FeatureSpec>& features,
                       const std::vector<std::vector<uint8_t>>& columns,
                       const std::vector<std::vector<std::string>>& string_columns, int64_t n, bool quantiles,
                       DatasetStats* stats) {
  ColumnSet out;
  for (size_t i = 0; i < features.size(); ++i) {
    const FeatureSpec& f = features[i];
    if (f.is_video()) continue;
    ColumnInput in;
    if (f.is_image()) {
      in = png_column(f, columns[i], n);
    } else if (f.dtype == "string") {
      in.strings = string_columns[i];
    } else {
      in = numeric_column(f, columns[i], n, quantiles, &(*stats)[f.key]);
    }
    out.add(column_spec(f), std::move(in));
  }
  return out;
}

// The five default columns that follow the user's (timestamp = frame_index / fps, frame_index,
// episode_index, index, task_index) and their statistics.
void add_default_columns(int64_t ep, int64_t from, double fps, const std::vector<int64_t>& task_index,
                         bool quantiles, ColumnSet* table, DatasetStats* stats) {
  const int64_t n = static_cast<int64_t>(task_index.size());
  std::vector<float> timestamp(n);
  std::vector<int64_t> frame_index(n), episode_index(n, ep), index(n);
  for (int64_t r = 0; r < n; ++r) {
    timestamp[r] = static_cast<float>(static_cast<double>(r) / fps);
    frame_index[r] = r;
    index[r] = from + r;
  }
  const std::pair<const char*, Array> defaults[] = {{"timestamp", Array::from_vector(timestamp, {n})},
                                                    {"frame_index", Array::from_vector(frame_index, {n})},
                                                    {"episode_index", Array::from_vector(episode_index, {n})},
                                                    {"index", Array::from_vector(index, {n})},
                                                    {"task_index", Array::from_vector(task_index, {n})}};
  for (const auto& [key, values] : defaults) {
    ColumnInput in;
    in.values = values;
    std::vector<double> v(n);
    for (int64_t k = 0; k < n; ++k) v[k] = values.value_as_double(k);
    (*stats)[key] = compute_feature_stats(v, n, 1, quantiles);
    table->add(column_spec(default_feature(key)), std::move(in));
  }
}

// The data file's Parquet options: LeRobot's `huggingface` schema metadata.
io::parquet::WriterOptions data_file_options(const std::vector<ColumnSpec>& specs) {
  io::parquet::WriterOptions options;
  options.key_value_metadata.push_back(
      {"huggingface", io::parquet::ParquetWriter::huggingface_metadata(specs)});
  return options;
}

// Writes the n rows of `table` to `path` in row groups of `group` rows.
void write_row_groups(const fs::path& path, const ColumnSet& table, const io::parquet::WriterOptions& options,
                      int64_t n, int64_t group) {
  fs::create_directories(path.parent_path());
  io::parquet::ParquetWriter writer(path.string(), table.specs, options);
  for (int64_t start = 0; start < n; start += group) {
    const int64_t end = std::min(n, start + group);
    std::vector<ColumnInput> part;
    for (size_t c = 0; c < table.specs.size(); ++c) {
      const ColumnInput& all = table.inputs[c];
      ColumnInput in;
      if (table.specs[c].kind == ColumnSpec::Kind::kString ||
          table.specs[c].kind == ColumnSpec::Kind::kImage) {
        in.strings.assign(all.strings.begin() + start, all.strings.begin() + end);
        if (table.specs[c].kind == ColumnSpec::Kind::kImage) {
          in.paths.assign(all.paths.begin() + start, all.paths.begin() + end);
        }
      } else {
        in.values = all.values.slice(start, end);
      }
      part.push_back(std::move(in));
    }
    writer.write_row_group(part);
  }
  writer.close();
}

// A camera's buffered frames as uint8 [n, H, W, 3].
Array camera_frames(const FeatureSpec& f, const std::vector<uint8_t>& bytes, int64_t n) {
  Array frames = Array::zeros(DType::kUInt8, {n, f.shape[0], f.shape[1], 3});
  std::memcpy(frames.raw_mutable(), bytes.data(), bytes.size());
  return frames;
}

// Camera statistics as LeRobot computes them: per channel, values / 255, over its evenly spaced
// frame sample; shape [3, 1, 1], count = the number of frames sampled. Computed from per-channel
// histograms of the uint8 values (the pixels take only 256 values): min / max and the quantiles
// (numpy's linear interpolation between order statistics) are exactly those of the sorted values,
// the mean is exact (an integer sum), the std is summed over 256 terms. Measured: ~0.4 ms per
// 224x224 frame instead of ~10 ms for sorting every sampled pixel.
FeatureStats camera_stats(const Array& frames, bool quantiles) {
  const std::vector<int64_t> sample = sample_indices(frames.dim(0));
  const int64_t pixels = frames.dim(1) * frames.dim(2);
  std::array<std::array<int64_t, 256>, 3> hist{};
  const uint8_t* data = static_cast<const uint8_t*>(frames.raw());
  for (const int64_t s : sample) {
    const uint8_t* p = data + s * pixels * 3;
    for (int64_t i = 0; i < pixels; ++i) {
      ++hist[0][p[3 * i]];
      ++hist[1][p[3 * i + 1]];
      ++hist[2][p[3 * i + 2]];
    }
  }
  const int64_t n = static_cast<int64_t>(sample.size()) * pixels;
  FeatureStats cam;
  std::vector<double> lo(3), hi(3), mean(3), std_dev(3);
  std::array<std::vector<double>, 5> q_values;
  const double qs[5] = {0.01, 0.10, 0.50, 0.90, 0.99};
  for (int c = 0; c < 3; ++c) {
    const auto& h = hist[static_cast<size_t>(c)];
    int first = 0, last = 255;
    while (h[static_cast<size_t>(first)] == 0) ++first;
    while (h[static_cast<size_t>(last)] == 0) --last;
    lo[static_cast<size_t>(c)] = first / 255.0;
    hi[static_cast<size_t>(c)] = last / 255.0;
    int64_t sum = 0;
    for (int k = 0; k < 256; ++k) sum += h[static_cast<size_t>(k)] * k;
    const double m = static_cast<double>(sum) / 255.0 / static_cast<double>(n);
    double var = 0;
    for (int k = 0; k < 256; ++k) {
      const double d = k / 255.0 - m;
      var += static_cast<double>(h[static_cast<size_t>(k)]) * d * d;
    }
    mean[static_cast<size_t>(c)] = m;
    std_dev[static_cast<size_t>(c)] = std::sqrt(var / static_cast<double>(n));
    // The value of rank r (0-based) in sorted order.
    auto at_rank = [&](int64_t r) {
      int64_t seen = 0;
      for (int k = 0; k < 256; ++k) {
        seen += h[static_cast<size_t>(k)];
        if (seen > r) return k / 255.0;
      }
      return 1.0;
    };
    for (int i = 0; i < 5; ++i) {
      const double pos = qs[i] * static_cast<double>(n - 1);
      const int64_t r = static_cast<int64_t>(std::floor(pos));
      const double a = at_rank(r), b = r + 1 < n ? at_rank(r + 1) : a;
      q_values[static_cast<size_t>(i)].push_back(a + (b - a) * (pos - static_cast<double>(r)));
    }
  }
  cam.values = {
      {"min", lo}, {"max", hi}, {"mean", mean}, {"std", std_dev}, {"count", {static_cast<double>(n)}}};
  if (quantiles) {
    const char* names[5] = {"q01", "q10", "q50", "q90", "q99"};
    for (int i = 0; i < 5; ++i) cam.values[names[i]] = q_values[static_cast<size_t>(i)];
  }
  cam.shape = {3, 1, 1};
  cam.values["count"] = {static_cast<double>(sample.size())};
  return cam;
}

}  // namespace

FeatureStats camera_statistics(const Array& frames, FormatVersion version) {
  if (frames.dtype() != DType::kUInt8 || frames.ndim() != 4 || frames.dim(3) != 3 || frames.dim(0) < 1)
    throw InvalidArgument(
        fmt::format("camera_statistics: expected uint8 [N, H, W, 3] frames, got {}", frames.describe()));
  return camera_stats(frames, version != FormatVersion::kV21);
}

// Steps 1-3 of save_episode() (the commit protocol in writer.h): writes the episode's data
// parquet and camera mp4s (v3.0: staged, then appended to the current file or published as the
// next one; v2.1: in place under names only this episode uses), recording in a FileTransaction
// what to undo. It advances copies of the writer's file cursors and fills in the episode's file
// locations; the writer itself changes only when save_episode() commits them.
class LeRobotDatasetWriter::EpisodeSave {
 public:
  EpisodeSave(const LeRobotDatasetWriter& writer, Episode* episode)
      : w_(writer),
        e_(episode),
        n_(episode->length),
        v21_(writer.options_.version == FormatVersion::kV21),
        tx_(writer.root_ / ".staging"),
        data_next_(writer.data_cursor_),
        video_next_(writer.video_cursors_) {}

  // Steps 1-2: the data file.
  void write_data(const ColumnSet& table) {
    const io::parquet::WriterOptions parquet = data_file_options(table.specs);
    const int64_t ep = e_->episode_index;
    if (v21_) {
      const std::string relative = expand_template(w_.info_.data_path, {}, w_.path_fields(ep), "data_path");
      write_row_groups(w_.root_ / relative, table, parquet, n_, w_.options_.row_group_size);
      e_->data_file = relative;
      return;
    }
    const fs::path staged = tx_.temp(fmt::format("episode-{:06d}.parquet", ep));
    write_row_groups(staged, table, parquet, n_, n_);  // v3.0: one row group per episode
    w_.step("data_staged");
    const FileCursor& current_cursor = w_.data_cursor_;
    const fs::path current = w_.root_ / file_at(w_.info_.data_path, current_cursor, "");
    if (fits(current_cursor, current, staged, w_.options_.data_files_size_in_mb)) {
      with_context(fmt::format("appending episode {} to {}", ep, current.string()), [&] {
        append_row_group(current, current_cursor.committed, staged, table.specs, parquet);
      });
      data_next_.committed += 1;
    } else {
      data_next_ = w_.next_file(current_cursor);
      data_next_.committed = 1;
      publish_new(staged, w_.root_ / file_at(w_.info_.data_path, data_next_, ""));
    }
    e_->data_file = file_at(w_.info_.data_path, data_next_, "");
    files_.data_chunk = data_next_.chunk;
    files_.data_file = data_next_.file;
    w_.step("data_published");
  }

  // Steps 1 and 3 for video camera `feature` (an index into user_features_): frames uint8
  // [n, H, W, 3] (encoded here), or `encoded`, an mp4 of the episode made elsewhere (copied).
  void write_video(size_t feature, const Array* frames, const fs::path* encoded) {
    const FeatureSpec& f = w_.user_features_[feature];
    const int64_t ep = e_->episode_index;
    with_context(fmt::format("episode {} camera '{}'", ep, f.key), [&] {
      auto produce = [&](const fs::path& target) {
        if (frames != nullptr) {
          io::encode_video(target, *frames, w_.options_.video);
          return;
        }
        const int64_t got = io::probe_video(*encoded, false).streams.at(0).num_frames;
        if (got != n_) {
          throw InvalidArgument(
              fmt::format("{}: holds {} frames, the episode has {}", encoded->string(), got, n_));
        }
        fs::copy_file(*encoded, target, fs::copy_options::overwrite_existing);
      };
      CameraSegment seg;
      seg.to_timestamp_s = static_cast<double>(n_) / w_.options_.fps;
      if (v21_) {
        seg.file =
            expand_template(*w_.info_.video_path, {{"video_key", f.key}}, w_.path_fields(ep), "video_path");
        fs::create_directories((w_.root_ / seg.file).parent_path());
        produce(w_.root_ / seg.file);
        e_->videos[f.key] = seg;
        return;
      }
      const fs::path staged = tx_.temp(fmt::format("episode-{:06d}-camera-{}.mp4", ep, feature));
      produce(staged);
      const FileCursor current_cursor =
          w_.video_cursors_.count(f.key) ? w_.video_cursors_.at(f.key) : FileCursor{};
      FileCursor& c = video_next_[f.key];
      const fs::path current = w_.root_ / file_at(*w_.info_.video_path, current_cursor, f.key);
      if (fits(current_cursor, current, staged, w_.options_.video_files_size_in_mb)) {
        const io::VideoSegment part = append_video(current, current_cursor.committed, staged);
        // Frame j of the episode is at (offset + j) / fps in the file: from_timestamp is that
        // offset, computed from integers.
        seg.from_timestamp_s = part.from_timestamp_s;
        seg.to_timestamp_s = part.to_timestamp_s;
        c.committed += n_;
      } else {
        c = w_.next_file(current_cursor);
        c.committed = n_;
        publish_new(staged, w_.root_ / file_at(*w_.info_.video_path, c, f.key));
      }
      seg.file = file_at(*w_.info_.video_path, c, f.key);
      files_.videos[f.key] = {c.chunk, c.file};
      e_->videos[f.key] = seg;
      w_.step("video_published:" + f.key);
    });
  }

  const EpisodeFiles& files() const { return files_; }
  const FileCursor& data_cursor() const { return data_next_; }
  const std::map<std::string, FileCursor>& video_cursors() const { return video_next_; }
  // The episode is committed (info.json counts it): keep the replaced and created files.
  void commit() { tx_.commit(); }

 private:
  // The file of `pattern` at cursor `c` (relative to the root); `video_key` for video paths.
  static fs::path file_at(const std::string& pattern, const FileCursor& c, const std::string& video_key) {
    return fs::path(expand_template(pattern,
                                    video_key.empty()
                                        ? std::map<std::string, std::string>{}
                                        : std::map<std::string, std::string>{{"video_key", video_key}},
                                    {{"chunk_index", c.chunk}, {"file_index", c.file}}, pattern));
  }
  // May the file at `c` take the staged file? LeRobot's rule: start a new file when current +
  // added >= limit. Files of imported episodes (committed < 0) are never appended to.
  static bool fits(const FileCursor& c, const fs::path& current, const fs::path& staged, double limit_mb) {
    if (c.file < 0 || c.committed < 0) return false;
    return static_cast<double>(fs::file_size(current)) + static_cast<double>(fs::file_size(staged)) <
           limit_mb * kBytesPerMb;
  }
  // A file no committed metadata names: published by rename, removed on rollback.
  void publish_new(const fs::path& staged, const fs::path& target) {
    fs::create_directories(target.parent_path());
    tx_.will_create(target);
    io::publish_file_atomically(staged, target);
  }
  // Step 2 when appending: `current` is rewritten as its first `committed` row groups (copied
  // byte for byte, never a stale uncommitted tail) followed by the staged episode's row group.
  void append_row_group(const fs::path& current, int64_t committed, const fs::path& staged,
                        const std::vector<ColumnSpec>& specs, const io::parquet::WriterOptions& parquet) {
    const auto old_file = io::parquet::ParquetReader::open(current.string());
    const auto new_file = io::parquet::ParquetReader::open(staged.string());
    if (old_file->num_row_groups() < committed) {
      throw FormatError(fmt::format("{}: has {} row groups, the committed episodes in it need {}",
                                    current.string(), old_file->num_row_groups(), committed));
    }
    std::vector<int> groups(static_cast<size_t>(committed));
    for (size_t g = 0; g < groups.size(); ++g) groups[g] = static_cast<int>(g);
    tx_.will_replace(current);
    io::parquet::ParquetWriter combined(current.string(), specs, parquet);
    combined.copy_row_groups(*old_file, groups);
    combined.copy_row_groups(*new_file, {0});
    combined.close();
  }
  // Step 3 when appending: the camera's current mp4 followed by the staged one (stream copy; the
  // committed frames keep their pts). Returns the episode's segment in the new file.
  io::VideoSegment append_video(const fs::path& current, int64_t committed_frames, const fs::path& staged) {
    tx_.will_replace(current);
    const std::vector<io::VideoSegment> parts = io::concat_videos({current, staged}, current);
    if (parts[0].num_frames != committed_frames || parts[1].num_frames != n_) {
      throw FormatError(
          fmt::format("{}: held {} frames (the committed episodes have {}), the episode {} "
                      "(expected {})",
                      current.string(), parts[0].num_frames, committed_frames, parts[1].num_frames, n_));
    }
    return parts[1];
  }

  const LeRobotDatasetWriter& w_;
  Episode* e_;
  const int64_t n_;
  const bool v21_;
  FileTransaction tx_;
  EpisodeFiles files_;
  FileCursor data_next_;
  std::map<std::string, FileCursor> video_next_;
};

int64_t LeRobotDatasetWriter::save_episode() {
  if (frames_without_videos_ && frames_ > 0)
    throw InvalidArgument(
        "save_episode: the episode was buffered without videos; use save_episode_with_videos");
  return save_episode_impl(nullptr);
}

int64_t LeRobotDatasetWriter::save_episode_with_videos(const std::map<std::string, EncodedVideo>& videos) {
  if (!frames_without_videos_ && frames_ > 0)
    throw InvalidArgument(
        "save_episode_with_videos: the episode was buffered with its videos; use save_episode");
  for (const FeatureSpec& f : user_features_) {
    if (f.is_video() && videos.count(f.key) == 0)
      throw InvalidArgument(fmt::format("save_episode_with_videos: no video for camera '{}'", f.key));
  }
  for (const auto& [key, _] : videos) {
    const auto it = std::find_if(user_features_.begin(), user_features_.end(),
                                 [&](const FeatureSpec& f) { return f.key == key && f.is_video(); });
    if (it == user_features_.end())
      throw InvalidArgument(
          fmt::format("save_episode_with_videos: '{}' is not a video camera of this dataset", key));
  }
  return save_episode_impl(&videos);
}

int64_t LeRobotDatasetWriter::save_episode_impl(const std::map<std::string, EncodedVideo>* videos) {
  if (frames_ == 0) throw InvalidArgument("save_episode: the episode has no frames");
  const int64_t ep = static_cast<int64_t>(episodes_.size());
  const int64_t n = static_cast<int64_t>(frames_);
  const bool quantiles = options_.version != FormatVersion::kV21;  // v3.0 adds q01 .. q99
  EpisodeTasks tasks = assign_tasks(tasks_, frame_tasks_);
  Episode e;
  e.episode_index = ep;
  e.length = n;
  e.tasks = tasks.episode_tasks;
  e.from_index = episodes_.empty() ? 0 : episodes_.back().to_index;
  e.to_index = e.from_index + n;

  // The data file's columns (user features but video cameras, then the defaults), with statistics.
  DatasetStats stats;
  ColumnSet table = user_columns(user_features_, columns_, string_columns_, n, quantiles, &stats);
  add_default_columns(ep, e.from_index, options_.fps, tasks.task_index, quantiles, &table, &stats);

  // Protocol steps 1-3: the files (see the header), then the camera statistics.
  EpisodeSave save(*this, &e);
  save.write_data(table);
  for (size_t i = 0; i < user_features_.size(); ++i) {
    const FeatureSpec& f = user_features_[i];
    if (!f.is_camera()) continue;
    if (videos != nullptr && f.is_video()) {
      const EncodedVideo& v = videos->at(f.key);
      save.write_video(i, nullptr, &v.mp4);
      stats[f.key] = v.stats;
      continue;
    }
    const Array frames = camera_frames(f, columns_[i], n);
    if (f.is_video()) save.write_video(i, &frames, nullptr);
    stats[f.key] = camera_stats(frames, quantiles);
  }

  // Steps 4-5: the metadata, info.json last (commit_episode restores the in-memory state if it
  // throws; `save` then rolls the files back).
  commit_episode(std::move(e), save.files(), std::move(stats), std::move(tasks.table));
  data_cursor_ = save.data_cursor();
  video_cursors_ = save.video_cursors();
  save.commit();
  step("committed");
  clear_episode();
  return ep;
}

namespace {

// v2.1's metadata tables: meta/tasks.jsonl, episodes.jsonl and episodes_stats.jsonl.
void write_v21_tables(const fs::path& meta, const std::vector<std::string>& task_table,
                      const std::vector<Episode>& episodes, const std::vector<DatasetStats>& episode_stats) {
  std::string tasks, episode_lines, stats;
  for (size_t t = 0; t < task_table.size(); ++t) {
    tasks += json{{"task_index", t}, {"task", task_table[t]}}.dump() + "\n";
  }
  for (size_t i = 0; i < episodes.size(); ++i) {
    const Episode& e = episodes[i];
    episode_lines +=
        json{{"episode_index", e.episode_index}, {"tasks", e.tasks}, {"length", e.length}}.dump() + "\n";
    json s = json::object();
    for (const auto& [key, f] : episode_stats[i]) s[key] = stats_json(f);
    stats += json{{"episode_index", e.episode_index}, {"stats", s}}.dump() + "\n";
  }
  write_text(meta / "tasks.jsonl", tasks);
  write_text(meta / "episodes.jsonl", episode_lines);
  write_text(meta / "episodes_stats.jsonl", stats);
}

// v3.0's meta/tasks.parquet as LeRobot writes it (pandas DataFrame.to_parquet of a frame indexed by
// the task strings): columns task_index, __index_level_0__ and the `pandas` schema metadata naming
// __index_level_0__ as the index. LeRobot reads a sample's task as tasks.iloc[task_index].name,
// i.e. from that index: a plain `task` column reads back as the row number (0, 1, ...).
void write_tasks_parquet(const fs::path& path, const std::vector<std::string>& tasks) {
  std::vector<ColumnSpec> specs = {{"task_index", ColumnSpec::Kind::kScalar, DType::kInt64},
                                   {"__index_level_0__", ColumnSpec::Kind::kString}};
  ColumnInput names, indices;
  names.strings = tasks;
  std::vector<int64_t> idx(tasks.size());
  for (size_t t = 0; t < idx.size(); ++t) idx[t] = static_cast<int64_t>(t);
  indices.values = Array::from_vector(idx, {static_cast<int64_t>(idx.size())});
  const nlohmann::json pandas = {{"index_columns", {"__index_level_0__"}},
                                 {"column_indexes",
                                  {{{"name", nullptr},
                                    {"field_name", nullptr},
                                    {"pandas_type", "unicode"},
                                    {"numpy_type", "object"},
                                    {"metadata", {{"encoding", "UTF-8"}}}}}},
                                 {"columns",
                                  {{{"name", "task_index"},
                                    {"field_name", "task_index"},
                                    {"pandas_type", "int64"},
                                    {"numpy_type", "int64"},
                                    {"metadata", nullptr}},
                                   {{"name", nullptr},
                                    {"field_name", "__index_level_0__"},
                                    {"pandas_type", "unicode"},
                                    {"numpy_type", "object"},
                                    {"metadata", nullptr}}}},
                                 {"creator", {{"library", "fluxvla"}, {"version", engine_version()}}},
                                 {"pandas_version", "2.3.3"}};
  io::parquet::WriterOptions options;
  options.key_value_metadata.push_back({"pandas", pandas.dump()});
  io::parquet::ParquetWriter writer(path.string(), specs, options);
  writer.write_row_group({indices, names});
  writer.close();
}

// The episode table's leading columns: index, tasks, length, data file, global frame range.
ColumnSet episode_columns(const std::vector<Episode>& episodes, const std::vector<int64_t>& data_chunk,
                          const std::vector<int64_t>& data_file) {
  const int64_t n = static_cast<int64_t>(episodes.size());
  std::vector<int64_t> ep(n), len(n), from(n), to(n);
  ColumnInput tasks;
  std::vector<int64_t> task_offsets{0};
  for (int64_t i = 0; i < n; ++i) {
    const Episode& e = episodes[i];
    ep[i] = e.episode_index;
    len[i] = e.length;
    from[i] = e.from_index;
    to[i] = e.to_index;
    tasks.strings.insert(tasks.strings.end(), e.tasks.begin(), e.tasks.end());
    task_offsets.push_back(static_cast<int64_t>(tasks.strings.size()));
  }
  tasks.offsets = Array::from_vector(task_offsets, {n + 1});
  ColumnSet out;
  out.add({"episode_index", ColumnSpec::Kind::kScalar, DType::kInt64}, values_input(ep));
  out.add({"tasks", ColumnSpec::Kind::kStringList}, std::move(tasks));
  out.add({"length", ColumnSpec::Kind::kScalar, DType::kInt64}, values_input(len));
  out.add({"data/chunk_index", ColumnSpec::Kind::kScalar, DType::kInt64}, values_input(data_chunk));
  out.add({"data/file_index", ColumnSpec::Kind::kScalar, DType::kInt64}, values_input(data_file));
  out.add({"dataset_from_index", ColumnSpec::Kind::kScalar, DType::kInt64}, values_input(from));
  out.add({"dataset_to_index", ColumnSpec::Kind::kScalar, DType::kInt64}, values_input(to));
  return out;
}

// A camera's columns of the episode table: its mp4's (chunk, file) per episode and the episode's
// time range in it.
void add_video_columns(const std::string& key, const std::vector<Episode>& episodes,
                       const std::vector<std::pair<int64_t, int64_t>>& files, ColumnSet* table) {
  const size_t n = episodes.size();
  std::vector<double> t0(n), t1(n);
  std::vector<int64_t> vchunk(n), vfile(n);
  for (size_t i = 0; i < n; ++i) {
    t0[i] = episodes[i].videos.at(key).from_timestamp_s;
    t1[i] = episodes[i].videos.at(key).to_timestamp_s;
    std::tie(vchunk[i], vfile[i]) = files[i];
  }
  const std::string p = "videos/" + key + "/";
  table->add({p + "chunk_index", ColumnSpec::Kind::kScalar, DType::kInt64}, values_input(vchunk));
  table->add({p + "file_index", ColumnSpec::Kind::kScalar, DType::kInt64}, values_input(vfile));
  table->add({p + "from_timestamp", ColumnSpec::Kind::kScalar, DType::kFloat64}, values_input(t0));
  table->add({p + "to_timestamp", ColumnSpec::Kind::kScalar, DType::kFloat64}, values_input(t1));
}

// Per episode, the statistics of one feature when they include the statistic being stored;
// nullptr where an episode has none (a null row).
using StatRows = std::vector<const FeatureStats*>;

// count: one int64 per episode that has it; null rows hold no element.
ColumnInput count_list_column(const StatRows& rows) {
  std::vector<int64_t> kept, offsets{0};
  for (const FeatureStats* row : rows) {
    if (row != nullptr) kept.push_back(static_cast<int64_t>(std::llround(row->get("count").at(0))));
    offsets.push_back(static_cast<int64_t>(kept.size()));
  }
  ColumnInput col;
  col.values = Array::from_vector(kept, {static_cast<int64_t>(kept.size())});
  col.offsets = Array::from_vector(offsets, {static_cast<int64_t>(rows.size()) + 1});
  return col;
}

// Every row in `shape` (images [3, 1, 1]): values [n, shape...], null rows as zero placeholders.
ColumnInput nested_list_column(const StatRows& rows, const std::string& stat, const Shape& shape) {
  std::vector<double> flat;
  for (const FeatureStats* row : rows) {
    if (row != nullptr) {
      const std::vector<double>& v = row->get(stat);
      flat.insert(flat.end(), v.begin(), v.end());
    } else {
      flat.insert(flat.end(), static_cast<size_t>(shape_numel(shape)), 0.0);  // placeholder of a null row
    }
  }
  Shape full{static_cast<int64_t>(rows.size())};
  full.insert(full.end(), shape.begin(), shape.end());
  ColumnInput col;
  col.values = Array::from_vector(flat, full);
  return col;
}

// Flat list<double> rows of any lengths; null rows hold no element.
ColumnInput flat_list_column(const StatRows& rows, const std::string& stat) {
  std::vector<double> flat;
  std::vector<int64_t> offsets{0};
  for (const FeatureStats* row : rows) {
    if (row != nullptr) {
      const std::vector<double>& v = row->get(stat);
      flat.insert(flat.end(), v.begin(), v.end());
    }
    offsets.push_back(static_cast<int64_t>(flat.size()));
  }
  ColumnInput col;
  col.values = Array::from_vector(flat, {static_cast<int64_t>(flat.size())});
  col.offsets = Array::from_vector(offsets, {static_cast<int64_t>(rows.size()) + 1});
  return col;
}

// The episode table's stats/<key>/<stat> column (list<double>; count list<int64>), one row per
// episode and null where an episode lacks the statistic; nothing when no episode has it. Stored
// nested when every episode that has it has it in one multi-dimensional shape (LeRobot writes
// image statistics as [3, 1, 1]), else as flat lists.
void add_stats_column(const std::string& key, const std::string& stat,
                      const std::vector<DatasetStats>& episode_stats, ColumnSet* table) {
  const int64_t n = static_cast<int64_t>(episode_stats.size());
  StatRows rows(static_cast<size_t>(n), nullptr);
  const FeatureStats* first = nullptr;
  for (int64_t i = 0; i < n; ++i) {
    const auto it = episode_stats[i].find(key);
    if (it == episode_stats[i].end() || !it->second.has(stat)) continue;
    rows[i] = &it->second;
    if (first == nullptr) first = rows[i];
  }
  if (first == nullptr) return;
  const bool is_count = stat == "count";
  ColumnSpec spec{"stats/" + key + "/" + stat, ColumnSpec::Kind::kList,
                  is_count ? DType::kInt64 : DType::kFloat64};
  ColumnInput col;
  if (is_count) {
    col = count_list_column(rows);
  } else {
    const int64_t numel = static_cast<int64_t>(first->get(stat).size());
    bool nested = first->shape.size() >= 2 && shape_numel(first->shape) == numel;
    for (const FeatureStats* row : rows) {
      if (row != nullptr &&
          (static_cast<int64_t>(row->get(stat).size()) != numel || row->shape != first->shape)) {
        nested = false;
      }
    }
    if (nested) {
      spec.list_shape.assign(first->shape.begin(), first->shape.end());
      col = nested_list_column(rows, stat, first->shape);
    } else {
      col = flat_list_column(rows, stat);
    }
  }
  if (std::find(rows.begin(), rows.end(), nullptr) != rows.end()) {
    Array validity = Array::zeros(DType::kBool, {n});
    for (int64_t i = 0; i < n; ++i) validity.mutable_span<bool>()[i] = rows[i] != nullptr;
    col.validity = validity;
  }
  table->add(std::move(spec), std::move(col));
}

// info.json: the dataset's totals (what readers trust, so it is written last: the commit point),
// its file layout and packing limits, and its features.
json info_json(const DatasetInfo& info, const LeRobotWriterOptions& options,
               const std::vector<Episode>& episodes, size_t num_tasks) {
  const bool v21 = options.version == FormatVersion::kV21;
  const int64_t frames = episodes.empty() ? 0 : episodes.back().to_index;
  json out;
  out["codebase_version"] = info.codebase_version;
  out["robot_type"] = info.robot_type ? json(*info.robot_type) : json(nullptr);
  out["total_episodes"] = episodes.size();
  out["total_frames"] = frames;
  out["total_tasks"] = num_tasks;
  if (v21) {
    out["total_videos"] = episodes.size() * info.video_keys().size();
    out["total_chunks"] = episodes.empty() ? 0 : (episodes.size() - 1) / options.chunks_size + 1;
  }
  out["chunks_size"] = options.chunks_size;
  if (!v21) {
    out["data_files_size_in_mb"] = options.data_files_size_in_mb;
    out["video_files_size_in_mb"] = options.video_files_size_in_mb;
  }
  out["fps"] = options.fps;
  out["splits"] = {{"train", fmt::format("0:{}", episodes.size())}};
  out["data_path"] = info.data_path;
  out["video_path"] = info.video_path ? json(*info.video_path) : json(nullptr);
  json features = json::object();
  for (const auto& f : info.features) features[f.key] = feature_json(f, options.fps, options.video);
  out["features"] = features;
  if (!options.extra_info_json.empty()) out["fluxvla"] = json::parse(options.extra_info_json);
  return out;
}

}  // namespace

void LeRobotDatasetWriter::write_episode_table(const fs::path& path) const {
  const size_t n = episodes_.size();
  std::vector<int64_t> data_chunk(n), data_file(n);
  for (size_t i = 0; i < n; ++i) {
    data_chunk[i] = episode_files_[i].data_chunk;
    data_file[i] = episode_files_[i].data_file;
  }
  ColumnSet table = episode_columns(episodes_, data_chunk, data_file);
  for (const auto& key : info_.video_keys()) {
    std::vector<std::pair<int64_t, int64_t>> files(n);
    for (size_t i = 0; i < n; ++i) files[i] = episode_files_[i].videos.at(key);
    add_video_columns(key, episodes_, files, &table);
  }
  // Per-episode statistics, flattened as LeRobot does: stats/<feature>/<stat>.
  for (const FeatureSpec& f : info_.features) {
    for (const char* stat : kStatOrder) add_stats_column(f.key, stat, episode_stats_, &table);
  }
  for (const char* key : {"meta/episodes/chunk_index", "meta/episodes/file_index"}) {
    table.add({key, ColumnSpec::Kind::kScalar, DType::kInt64}, values_input(std::vector<int64_t>(n, 0)));
  }
  fs::create_directories(path.parent_path());
  if (n > 0) {
    io::parquet::ParquetWriter writer(path.string(), table.specs);
    writer.write_row_group(table.inputs);
    writer.close();
  }
}

void LeRobotDatasetWriter::write_metadata(bool with_steps) {
  const fs::path meta = root_ / "meta";
  if (options_.version == FormatVersion::kV21) {
    write_v21_tables(meta, tasks_, episodes_, episode_stats_);
  } else {
    write_tasks_parquet(meta / "tasks.parquet", tasks_);
    write_episode_table(meta / "episodes" / "chunk-000" / "file-000.parquet");
    json s = json::object();
    for (const auto& [key, f] : aggregate_stats(episode_stats_)) s[key] = stats_json(f);
    write_text(meta / "stats.json", s.dump(2));
  }
  const json info = info_json(info_, options_, episodes_, tasks_.size());
  if (with_steps) step("metadata_written");
  write_text(meta / "info.json", info.dump(4));  // the commit point
}

}  // namespace fluxvla::data::lerobot
