#include "fluxvla/data/lerobot/writer.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <nlohmann/json.hpp>
#include <tuple>

#include "fluxvla/core/error.h"
#include "fluxvla/core/logging.h"
#include "fluxvla/io/atomic_file_writer.h"
#include "fluxvla/io/parquet/reader.h"
#include "fluxvla/io/parquet/writer.h"
#include "fluxvla/io/png.h"
#include "fluxvla/io/video_concat.h"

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

void LeRobotDatasetWriter::add_frame(const Sample& frame) {
  // Validate everything before touching the buffer.
  for (const FeatureSpec& f : user_features_) {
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
    if (f.dtype == "string") {
      string_columns_[i].push_back(frame.string(f.key));
      continue;
    }
    const Array& a = frame.array(f.key);
    const uint8_t* p = static_cast<const uint8_t*>(a.raw());
    columns_[i].insert(columns_[i].end(), p, p + a.nbytes());
  }
  frame_tasks_.push_back(frame.string("task"));
  ++frames_;
}

void LeRobotDatasetWriter::clear_episode() {
  for (auto& c : columns_) c.clear();
  for (auto& c : string_columns_) c.clear();
  frame_tasks_.clear();
  frames_ = 0;
}

int64_t LeRobotDatasetWriter::save_episode() {
  if (frames_ == 0) throw InvalidArgument("save_episode: the episode has no frames");
  const int64_t ep = static_cast<int64_t>(episodes_.size());
  const int64_t n = static_cast<int64_t>(frames_);
  const bool v21 = options_.version == FormatVersion::kV21;
  const int64_t from = episodes_.empty() ? 0 : episodes_.back().to_index;

  std::vector<std::string> tasks = tasks_;
  std::vector<int64_t> task_index(n);
  std::vector<std::string> episode_tasks;
  for (int64_t r = 0; r < n; ++r) {
    auto it = std::find(tasks.begin(), tasks.end(), frame_tasks_[r]);
    if (it == tasks.end()) it = tasks.insert(tasks.end(), frame_tasks_[r]);
    task_index[r] = it - tasks.begin();
    if (std::find(episode_tasks.begin(), episode_tasks.end(), frame_tasks_[r]) == episode_tasks.end()) {
      episode_tasks.push_back(frame_tasks_[r]);
    }
  }

  Episode e;
  e.episode_index = ep;
  e.length = n;
  e.tasks = episode_tasks;
  e.from_index = from;
  e.to_index = from + n;
  DatasetStats stats;
  const bool quantiles = !v21;

  // Data file: user features (cameras excluded) then the defaults.
  std::vector<ColumnSpec> specs;
  std::vector<ColumnInput> inputs;
  for (size_t i = 0; i < user_features_.size(); ++i) {
    const FeatureSpec& f = user_features_[i];
    if (f.is_video()) continue;
    specs.push_back(column_spec(f));
    ColumnInput in;
    if (f.is_image()) {
      // Each frame as a PNG file in the {bytes, path} struct, as HF datasets stores images.
      const size_t frame_bytes = columns_[i].size() / static_cast<size_t>(n);
      for (int64_t r = 0; r < n; ++r) {
        const Array img =
            Array::borrow_readonly(columns_[i].data() + r * frame_bytes, DType::kUInt8, f.shape);
        in.strings.push_back(io::encode_png(img));
        in.paths.push_back(fmt::format("frame_{:06d}.png", r));
      }
    } else if (f.dtype == "string") {
      in.strings = string_columns_[i];
    } else {
      const DType dtype = *f.numeric_dtype();
      Shape shape{n};
      if (f.shape != Shape{1}) shape.insert(shape.end(), f.shape.begin(), f.shape.end());
      in.values = Array::zeros(dtype, shape);
      std::memcpy(in.values.raw_mutable(), columns_[i].data(), columns_[i].size());
      const int64_t dim = shape_numel(f.shape);
      std::vector<double> values(n * dim);
      for (int64_t k = 0; k < n * dim; ++k) values[k] = in.values.value_as_double(k);
      stats[f.key] = compute_feature_stats(values, n, dim, quantiles);
      if (f.shape.size() >= 2) stats[f.key].shape = f.shape;  // per element, in the feature's shape
    }
    inputs.push_back(std::move(in));
  }
  std::vector<float> timestamp(n);
  std::vector<int64_t> frame_index(n), episode_index(n, ep), index(n);
  for (int64_t r = 0; r < n; ++r) {
    timestamp[r] = static_cast<float>(static_cast<double>(r) / options_.fps);
    frame_index[r] = r;
    index[r] = from + r;
  }
  const std::pair<const char*, Array> defaults[] = {{"timestamp", Array::from_vector(timestamp, {n})},
                                                    {"frame_index", Array::from_vector(frame_index, {n})},
                                                    {"episode_index", Array::from_vector(episode_index, {n})},
                                                    {"index", Array::from_vector(index, {n})},
                                                    {"task_index", Array::from_vector(task_index, {n})}};
  for (const auto& [key, values] : defaults) {
    specs.push_back(column_spec(default_feature(key)));
    ColumnInput in;
    in.values = values;
    std::vector<double> v(n);
    for (int64_t k = 0; k < n; ++k) v[k] = values.value_as_double(k);
    stats[key] = compute_feature_stats(v, n, 1, quantiles);
    inputs.push_back(std::move(in));
  }
  io::parquet::WriterOptions parquet;
  parquet.key_value_metadata.push_back(
      {"huggingface", io::parquet::ParquetWriter::huggingface_metadata(specs)});
  // v2.1 writes each file under its final name (one per episode, named by it: a file of an
  // uncommitted episode is never referenced). v3.0 stages the episode's files, then appends them
  // to the current files or starts new ones; see the crash-safety argument in the header.
  FileTransaction tx(root_ / ".staging");
  EpisodeFiles files;
  FileCursor data_next = data_cursor_;
  std::map<std::string, FileCursor> video_next = video_cursors_;
  auto file_name = [&](const std::string& pattern, const FileCursor& c, const std::string& key) {
    return fs::path(expand_template(pattern,
                                    key.empty() ? std::map<std::string, std::string>{}
                                                : std::map<std::string, std::string>{{"video_key", key}},
                                    {{"chunk_index", c.chunk}, {"file_index", c.file}}, pattern));
  };
  // May `c` take `add_bytes` more? LeRobot's rule: start a new file when current + added >= limit.
  auto fits = [&](const FileCursor& c, const fs::path& current, double add_bytes, double limit_mb) {
    if (c.file < 0 || c.committed < 0) return false;
    return static_cast<double>(fs::file_size(current)) + add_bytes < limit_mb * kBytesPerMb;
  };
  {
    const fs::path data_path =
        v21 ? root_ / expand_template(info_.data_path, {}, path_fields(ep), "data_path")
            : tx.temp(fmt::format("episode-{:06d}.parquet", ep));
    fs::create_directories(data_path.parent_path());
    io::parquet::ParquetWriter writer(data_path.string(), specs, parquet);
    const int64_t group = v21 ? options_.row_group_size : n;  // v3.0: one row group per episode
    for (int64_t start = 0; start < n; start += group) {
      const int64_t end = std::min(n, start + group);
      std::vector<ColumnInput> part;
      for (size_t c = 0; c < specs.size(); ++c) {
        ColumnInput in;
        if (specs[c].kind == ColumnSpec::Kind::kString || specs[c].kind == ColumnSpec::Kind::kImage) {
          in.strings.assign(inputs[c].strings.begin() + start, inputs[c].strings.begin() + end);
          if (specs[c].kind == ColumnSpec::Kind::kImage) {
            in.paths.assign(inputs[c].paths.begin() + start, inputs[c].paths.begin() + end);
          }
        } else {
          in.values = inputs[c].values.slice(start, end);
        }
        part.push_back(std::move(in));
      }
      writer.write_row_group(part);
    }
    writer.close();
    if (v21) {
      e.data_file = expand_template(info_.data_path, {}, path_fields(ep), "data_path");
    } else {
      step("data_staged");
      const fs::path current = root_ / file_name(info_.data_path, data_cursor_, "");
      if (fits(data_cursor_, current, static_cast<double>(fs::file_size(data_path)),
               options_.data_files_size_in_mb)) {
        with_context(fmt::format("appending episode {} to {}", ep, current.string()), [&] {
          const auto old_file = io::parquet::ParquetReader::open(current.string());
          const auto new_file = io::parquet::ParquetReader::open(data_path.string());
          if (old_file->num_row_groups() < data_cursor_.committed) {
            throw FormatError(fmt::format("{}: has {} row groups, the committed episodes in it need {}",
                                          current.string(), old_file->num_row_groups(),
                                          data_cursor_.committed));
          }
          std::vector<int> committed(static_cast<size_t>(data_cursor_.committed));
          for (size_t g = 0; g < committed.size(); ++g) committed[g] = static_cast<int>(g);
          tx.will_replace(current);
          io::parquet::ParquetWriter combined(current.string(), specs, parquet);
          combined.copy_row_groups(*old_file, committed);  // only committed groups: never a stale tail
          combined.copy_row_groups(*new_file, {0});
          combined.close();
        });
        data_next.committed += 1;
      } else {
        data_next = next_file(data_cursor_);
        data_next.committed = 1;
        const fs::path target = root_ / file_name(info_.data_path, data_next, "");
        fs::create_directories(target.parent_path());
        tx.will_create(target);
        io::publish_file_atomically(data_path, target);
      }
      e.data_file = file_name(info_.data_path, data_next, "");
      files.data_chunk = data_next.chunk;
      files.data_file = data_next.file;
      step("data_published");
    }
  }

  // Videos and camera statistics.
  for (size_t i = 0; i < user_features_.size(); ++i) {
    const FeatureSpec& f = user_features_[i];
    if (!f.is_camera()) continue;
    Array frames = Array::zeros(DType::kUInt8, {n, f.shape[0], f.shape[1], 3});
    std::memcpy(frames.raw_mutable(), columns_[i].data(), columns_[i].size());
    if (f.is_video()) {
      with_context(fmt::format("episode {} camera '{}'", ep, f.key), [&] {
        CameraSegment seg;
        seg.to_timestamp_s = static_cast<double>(n) / options_.fps;
        if (v21) {
          seg.file =
              expand_template(*info_.video_path, {{"video_key", f.key}}, path_fields(ep), "video_path");
          fs::create_directories((root_ / seg.file).parent_path());
          io::encode_video(root_ / seg.file, frames, options_.video);
          e.videos[f.key] = seg;
          return;
        }
        const fs::path staged = tx.temp(fmt::format("episode-{:06d}-camera-{}.mp4", ep, i));
        io::encode_video(staged, frames, options_.video);
        const FileCursor current_cursor =
            video_cursors_.count(f.key) ? video_cursors_.at(f.key) : FileCursor{};
        FileCursor& c = video_next[f.key];
        const fs::path current = root_ / file_name(*info_.video_path, current_cursor, f.key);
        if (fits(current_cursor, current, static_cast<double>(fs::file_size(staged)),
                 options_.video_files_size_in_mb)) {
          tx.will_replace(current);
          const std::vector<io::VideoSegment> parts = io::concat_videos({current, staged}, current);
          if (parts[0].num_frames != current_cursor.committed || parts[1].num_frames != n) {
            throw FormatError(fmt::format(
                "{}: held {} frames (the committed episodes have {}), the episode {} "
                "(expected {})",
                current.string(), parts[0].num_frames, current_cursor.committed, parts[1].num_frames, n));
          }
          // Frame j of the episode is at (offset + j) / fps in the file: from_timestamp is that
          // offset, computed from integers.
          seg.from_timestamp_s = parts[1].from_timestamp_s;
          seg.to_timestamp_s = parts[1].to_timestamp_s;
          c.committed += n;
        } else {
          c = next_file(current_cursor);
          c.committed = n;
          const fs::path target = root_ / file_name(*info_.video_path, c, f.key);
          fs::create_directories(target.parent_path());
          tx.will_create(target);
          io::publish_file_atomically(staged, target);
        }
        seg.file = file_name(*info_.video_path, c, f.key);
        files.videos[f.key] = {c.chunk, c.file};
        e.videos[f.key] = seg;
        step("video_published:" + f.key);
      });
    }
    // Per channel over the sampled frames, values / 255.
    const std::vector<int64_t> sample = sample_indices(n);
    const int64_t pixels = f.shape[0] * f.shape[1];
    std::vector<double> values(sample.size() * pixels * 3);
    const uint8_t* data = static_cast<const uint8_t*>(frames.raw());
    size_t k = 0;
    for (const int64_t s : sample) {
      for (int64_t p = 0; p < pixels * 3; ++p) values[k++] = data[s * pixels * 3 + p] / 255.0;
    }
    FeatureStats cam =
        compute_feature_stats(values, static_cast<int64_t>(sample.size() * pixels), 3, quantiles);
    cam.shape = {3, 1, 1};
    cam.values["count"] = {static_cast<double>(sample.size())};
    stats[f.key] = cam;
  }

  commit_episode(std::move(e), std::move(files), std::move(stats), std::move(tasks));
  data_cursor_ = data_next;
  video_cursors_ = video_next;
  tx.commit();
  step("committed");
  clear_episode();
  return ep;
}

void LeRobotDatasetWriter::write_metadata(bool with_steps) {
  const int64_t frames = episodes_.empty() ? 0 : episodes_.back().to_index;
  const bool v21 = options_.version == FormatVersion::kV21;
  const fs::path meta = root_ / "meta";
  if (v21) {
    std::string tasks, episodes, stats;
    for (size_t t = 0; t < tasks_.size(); ++t)
      tasks += json{{"task_index", t}, {"task", tasks_[t]}}.dump() + "\n";
    for (size_t i = 0; i < episodes_.size(); ++i) {
      const Episode& e = episodes_[i];
      episodes +=
          json{{"episode_index", e.episode_index}, {"tasks", e.tasks}, {"length", e.length}}.dump() + "\n";
      json s = json::object();
      for (const auto& [key, f] : episode_stats_[i]) s[key] = stats_json(f);
      stats += json{{"episode_index", e.episode_index}, {"stats", s}}.dump() + "\n";
    }
    write_text(meta / "tasks.jsonl", tasks);
    write_text(meta / "episodes.jsonl", episodes);
    write_text(meta / "episodes_stats.jsonl", stats);
  } else {
    {
      std::vector<ColumnSpec> specs = {{"task", ColumnSpec::Kind::kString},
                                       {"task_index", ColumnSpec::Kind::kScalar, DType::kInt64}};
      ColumnInput names, indices;
      names.strings = tasks_;
      std::vector<int64_t> idx(tasks_.size());
      for (size_t t = 0; t < idx.size(); ++t) idx[t] = static_cast<int64_t>(t);
      indices.values = Array::from_vector(idx, {static_cast<int64_t>(idx.size())});
      io::parquet::ParquetWriter writer((meta / "tasks.parquet").string(), specs);
      writer.write_row_group({names, indices});
      writer.close();
    }
    {
      std::vector<ColumnSpec> specs = {{"episode_index", ColumnSpec::Kind::kScalar, DType::kInt64},
                                       {"tasks", ColumnSpec::Kind::kStringList},
                                       {"length", ColumnSpec::Kind::kScalar, DType::kInt64},
                                       {"data/chunk_index", ColumnSpec::Kind::kScalar, DType::kInt64},
                                       {"data/file_index", ColumnSpec::Kind::kScalar, DType::kInt64},
                                       {"dataset_from_index", ColumnSpec::Kind::kScalar, DType::kInt64},
                                       {"dataset_to_index", ColumnSpec::Kind::kScalar, DType::kInt64}};
      const int64_t n = static_cast<int64_t>(episodes_.size());
      std::vector<ColumnInput> in_stats;
      std::vector<int64_t> ep(n), len(n), chunk(n), file(n), from(n), to(n);
      ColumnInput task_column;
      std::vector<int64_t> task_offsets{0};
      for (int64_t i = 0; i < n; ++i) {
        const Episode& e = episodes_[i];
        ep[i] = e.episode_index;
        len[i] = e.length;
        chunk[i] = episode_files_[i].data_chunk;
        file[i] = episode_files_[i].data_file;
        from[i] = e.from_index;
        to[i] = e.to_index;
        task_column.strings.insert(task_column.strings.end(), e.tasks.begin(), e.tasks.end());
        task_offsets.push_back(static_cast<int64_t>(task_column.strings.size()));
      }
      task_column.offsets = Array::from_vector(task_offsets, {n + 1});
      std::vector<ColumnInput> in(7);
      in[0].values = Array::from_vector(ep, {n});
      in[1] = task_column;
      in[2].values = Array::from_vector(len, {n});
      in[3].values = Array::from_vector(chunk, {n});
      in[4].values = Array::from_vector(file, {n});
      in[5].values = Array::from_vector(from, {n});
      in[6].values = Array::from_vector(to, {n});
      for (const auto& key : info_.video_keys()) {
        std::vector<double> t0(n), t1(n);
        std::vector<int64_t> vchunk(n), vfile(n);
        for (int64_t i = 0; i < n; ++i) {
          t0[i] = episodes_[i].videos.at(key).from_timestamp_s;
          t1[i] = episodes_[i].videos.at(key).to_timestamp_s;
          std::tie(vchunk[i], vfile[i]) = episode_files_[i].videos.at(key);
        }
        const std::string p = "videos/" + key + "/";
        specs.push_back({p + "chunk_index", ColumnSpec::Kind::kScalar, DType::kInt64});
        specs.push_back({p + "file_index", ColumnSpec::Kind::kScalar, DType::kInt64});
        specs.push_back({p + "from_timestamp", ColumnSpec::Kind::kScalar, DType::kFloat64});
        specs.push_back({p + "to_timestamp", ColumnSpec::Kind::kScalar, DType::kFloat64});
        ColumnInput a, b, c, d;
        a.values = Array::from_vector(vchunk, {n});
        b.values = Array::from_vector(vfile, {n});
        c.values = Array::from_vector(t0, {n});
        d.values = Array::from_vector(t1, {n});
        in.push_back(a);
        in.push_back(b);
        in.push_back(c);
        in.push_back(d);
      }
      // Per-episode statistics, flattened as LeRobot does: stats/<feature>/<stat>.
      for (const FeatureSpec& f : info_.features) {
        for (const char* stat : kStatOrder) {
          const FeatureStats* first = nullptr;
          for (const DatasetStats& st : episode_stats_) {
            const auto it = st.find(f.key);
            if (it != st.end() && it->second.has(stat)) {
              first = &it->second;
              break;
            }
          }
          if (first == nullptr) continue;
          const bool is_count = std::string(stat) == "count";
          ColumnSpec spec{"stats/" + f.key + "/" + stat, ColumnSpec::Kind::kList,
                          is_count ? DType::kInt64 : DType::kFloat64};
          const int64_t numel = is_count ? 1 : static_cast<int64_t>(first->get(stat).size());
          // Nested when every episode has it in the same multi-dimensional shape (images [3, 1, 1]).
          bool nested = !is_count && first->shape.size() >= 2 && shape_numel(first->shape) == numel;
          std::vector<bool> valid(n, false);
          for (int64_t i = 0; i < n; ++i) {
            const auto it = episode_stats_[i].find(f.key);
            if (it == episode_stats_[i].end() || !it->second.has(stat)) continue;
            valid[i] = true;
            const auto& v = it->second.get(stat);
            if (static_cast<int64_t>(v.size()) != numel || it->second.shape != first->shape) nested = false;
          }
          ColumnInput col;
          std::vector<double> flat;
          std::vector<int64_t> counts, offsets{0};
          Array validity = Array::zeros(DType::kBool, {n});
          for (int64_t i = 0; i < n; ++i) {
            validity.mutable_span<bool>()[i] = valid[i];
            if (valid[i]) {
              const auto& v = episode_stats_[i].at(f.key).get(stat);
              if (is_count) {
                counts.push_back(static_cast<int64_t>(std::llround(v.at(0))));
              } else {
                flat.insert(flat.end(), v.begin(), v.end());
              }
            } else if (nested) {
              flat.insert(flat.end(), static_cast<size_t>(numel), 0.0);  // placeholder of a null row
            } else if (is_count) {
              counts.push_back(0);  // dropped: the row is null
            }
            offsets.push_back(is_count ? static_cast<int64_t>(counts.size())
                                       : static_cast<int64_t>(flat.size()));
          }
          if (is_count) {
            // Null rows hold no element: rebuild the offsets over the valid counts only.
            std::vector<int64_t> kept, offs{0};
            for (int64_t i = 0; i < n; ++i) {
              if (valid[i]) kept.push_back(counts[i]);
              offs.push_back(static_cast<int64_t>(kept.size()));
            }
            col.values = Array::from_vector(kept, {static_cast<int64_t>(kept.size())});
            col.offsets = Array::from_vector(offs, {n + 1});
          } else if (nested) {
            spec.list_shape.assign(first->shape.begin(), first->shape.end());
            Shape shape{n};
            shape.insert(shape.end(), first->shape.begin(), first->shape.end());
            col.values = Array::from_vector(flat, shape);
          } else {
            col.values = Array::from_vector(flat, {static_cast<int64_t>(flat.size())});
            col.offsets = Array::from_vector(offsets, {n + 1});
          }
          if (std::find(valid.begin(), valid.end(), false) != valid.end()) col.validity = validity;
          specs.push_back(spec);
          in_stats.push_back(std::move(col));
        }
      }
      for (const char* key : {"meta/episodes/chunk_index", "meta/episodes/file_index"}) {
        specs.push_back({key, ColumnSpec::Kind::kScalar, DType::kInt64});
        ColumnInput zero;
        zero.values = Array::from_vector(std::vector<int64_t>(n, 0), {n});
        in_stats.push_back(std::move(zero));
      }
      for (auto& c : in_stats) in.push_back(std::move(c));
      const fs::path path = meta / "episodes" / "chunk-000" / "file-000.parquet";
      fs::create_directories(path.parent_path());
      if (n > 0) {
        io::parquet::ParquetWriter writer(path.string(), specs);
        writer.write_row_group(in);
        writer.close();
      }
    }
    json s = json::object();
    for (const auto& [key, f] : aggregate_stats(episode_stats_)) s[key] = stats_json(f);
    write_text(meta / "stats.json", s.dump(2));
  }
  json info;
  info["codebase_version"] = info_.codebase_version;
  info["robot_type"] = info_.robot_type ? json(*info_.robot_type) : json(nullptr);
  info["total_episodes"] = episodes_.size();
  info["total_frames"] = frames;
  info["total_tasks"] = tasks_.size();
  if (v21) {
    info["total_videos"] = episodes_.size() * info_.video_keys().size();
    info["total_chunks"] = episodes_.empty() ? 0 : (episodes_.size() - 1) / options_.chunks_size + 1;
  }
  info["chunks_size"] = options_.chunks_size;
  if (!v21) {
    info["data_files_size_in_mb"] = options_.data_files_size_in_mb;
    info["video_files_size_in_mb"] = options_.video_files_size_in_mb;
  }
  info["fps"] = options_.fps;
  info["splits"] = {{"train", fmt::format("0:{}", episodes_.size())}};
  info["data_path"] = info_.data_path;
  info["video_path"] = info_.video_path ? json(*info_.video_path) : json(nullptr);
  json features = json::object();
  for (const auto& f : info_.features) features[f.key] = feature_json(f, options_.fps, options_.video);
  info["features"] = features;
  if (!options_.extra_info_json.empty()) info["fluxvla"] = json::parse(options_.extra_info_json);
  if (with_steps) step("metadata_written");
  write_text(meta / "info.json", info.dump(4));  // the commit point
}

}  // namespace fluxvla::data::lerobot
