#include "fluxvla/data/lerobot/writer.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <nlohmann/json.hpp>

#include "fluxvla/core/error.h"
#include "fluxvla/io/atomic_file_writer.h"
#include "fluxvla/io/parquet/writer.h"
#include "fluxvla/io/png.h"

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

json stats_json(const FeatureStats& f) {
  json out = json::object();
  for (const auto& [name, v] : f.values) {
    if (name == "count") {
      out[name] = json::array({static_cast<int64_t>(v[0])});
    } else if (f.shape.size() == 3) {  // images: [3, 1, 1] nested lists, as LeRobot writes
      json c = json::array();
      for (double x : v) c.push_back(json::array({json::array({x})}));
      out[name] = c;
    } else {
      out[name] = v;
    }
  }
  return out;
}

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
      if (f.shape.size() != 1 || f.shape[0] <= 0) {
        throw InvalidArgument(
            fmt::format("dataset writer: feature '{}' needs shape [1] or [D], got {} (2-D+ features are not "
                        "supported yet)",
                        f.key, shape_to_string(f.shape)));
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
  const std::map<std::string, int64_t> ints = path_fields(ep);
  Episode e;
  e.episode_index = ep;
  e.length = length;
  e.tasks = episode_tasks;
  e.from_index = episodes_.empty() ? 0 : episodes_.back().to_index;
  e.to_index = e.from_index + length;
  e.data_file = expand_template(info_.data_path, {}, ints, "data_path");
  auto copy = [&](const fs::path& from, const fs::path& to) {
    fs::create_directories((root_ / to).parent_path());
    const fs::path tmp = io::temp_path_for(root_ / to);
    fs::copy_file(from, tmp, fs::copy_options::overwrite_existing);
    io::publish_file_atomically(tmp, root_ / to);
  };
  copy(data_file, e.data_file);
  for (const auto& key : info_.video_keys()) {
    const auto it = videos.find(key);
    if (it == videos.end())
      throw InvalidArgument(fmt::format("import_episode {}: no video for camera '{}'", ep, key));
    CameraSegment seg;
    seg.file = expand_template(*info_.video_path, {{"video_key", key}}, ints, "video_path");
    seg.to_timestamp_s = static_cast<double>(length) / options_.fps;
    copy(it->second, seg.file);
    e.videos[key] = seg;
  }
  commit_episode(std::move(e), stats, tasks_);
  return ep;
}

std::map<std::string, int64_t> LeRobotDatasetWriter::path_fields(int64_t ep) const {
  const int64_t chunk = ep / options_.chunks_size;
  if (options_.version == FormatVersion::kV21) return {{"episode_chunk", chunk}, {"episode_index", ep}};
  return {{"chunk_index", chunk}, {"file_index", ep % options_.chunks_size}};
}

void LeRobotDatasetWriter::commit_episode(Episode episode, DatasetStats stats,
                                          std::vector<std::string> tasks) {
  std::vector<std::string> old_tasks = std::move(tasks_);
  tasks_ = std::move(tasks);
  episodes_.push_back(std::move(episode));
  episode_stats_.push_back(std::move(stats));
  try {
    write_metadata();
  } catch (...) {
    episodes_.pop_back();
    episode_stats_.pop_back();
    tasks_ = std::move(old_tasks);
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
  const std::map<std::string, int64_t> ints = path_fields(ep);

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
  e.data_file = expand_template(info_.data_path, {}, ints, "data_path");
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
      if (f.shape != Shape{1}) shape.push_back(f.shape[0]);
      in.values = Array::zeros(dtype, shape);
      std::memcpy(in.values.raw_mutable(), columns_[i].data(), columns_[i].size());
      const int64_t dim = shape_numel(f.shape);
      std::vector<double> values(n * dim);
      for (int64_t k = 0; k < n * dim; ++k) values[k] = in.values.value_as_double(k);
      stats[f.key] = compute_feature_stats(values, n, dim, quantiles);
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
  const fs::path data_path = root_ / e.data_file;
  fs::create_directories(data_path.parent_path());
  {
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
  }

  // Videos and camera statistics.
  for (size_t i = 0; i < user_features_.size(); ++i) {
    const FeatureSpec& f = user_features_[i];
    if (!f.is_camera()) continue;
    Array frames = Array::zeros(DType::kUInt8, {n, f.shape[0], f.shape[1], 3});
    std::memcpy(frames.raw_mutable(), columns_[i].data(), columns_[i].size());
    if (f.is_video()) {
      CameraSegment seg;
      seg.file = expand_template(*info_.video_path, {{"video_key", f.key}}, ints, "video_path");
      seg.to_timestamp_s = static_cast<double>(n) / options_.fps;
      fs::create_directories((root_ / seg.file).parent_path());
      with_context(fmt::format("episode {} camera '{}'", ep, f.key),
                   [&] { io::encode_video(root_ / seg.file, frames, options_.video); });
      e.videos[f.key] = seg;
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

  commit_episode(std::move(e), std::move(stats), std::move(tasks));
  clear_episode();
  return ep;
}

void LeRobotDatasetWriter::write_metadata() {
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
      std::vector<int64_t> ep(n), len(n), chunk(n), file(n), from(n), to(n);
      ColumnInput task_column;
      std::vector<int64_t> task_offsets{0};
      for (int64_t i = 0; i < n; ++i) {
        const Episode& e = episodes_[i];
        ep[i] = e.episode_index;
        len[i] = e.length;
        chunk[i] = e.episode_index / options_.chunks_size;
        file[i] = e.episode_index % options_.chunks_size;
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
        for (int64_t i = 0; i < n; ++i) {
          t0[i] = episodes_[i].videos.at(key).from_timestamp_s;
          t1[i] = episodes_[i].videos.at(key).to_timestamp_s;
        }
        const std::string p = "videos/" + key + "/";
        specs.push_back({p + "chunk_index", ColumnSpec::Kind::kScalar, DType::kInt64});
        specs.push_back({p + "file_index", ColumnSpec::Kind::kScalar, DType::kInt64});
        specs.push_back({p + "from_timestamp", ColumnSpec::Kind::kScalar, DType::kFloat64});
        specs.push_back({p + "to_timestamp", ColumnSpec::Kind::kScalar, DType::kFloat64});
        ColumnInput a, b, c, d;
        a.values = Array::from_vector(chunk, {n});
        b.values = Array::from_vector(file, {n});
        c.values = Array::from_vector(t0, {n});
        d.values = Array::from_vector(t1, {n});
        in.push_back(a);
        in.push_back(b);
        in.push_back(c);
        in.push_back(d);
      }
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
    info["data_files_size_in_mb"] = 100;
    info["video_files_size_in_mb"] = 200;
  }
  info["fps"] = options_.fps;
  info["splits"] = {{"train", fmt::format("0:{}", episodes_.size())}};
  info["data_path"] = info_.data_path;
  info["video_path"] = info_.video_path ? json(*info_.video_path) : json(nullptr);
  json features = json::object();
  for (const auto& f : info_.features) features[f.key] = feature_json(f, options_.fps, options_.video);
  info["features"] = features;
  if (!options_.extra_info_json.empty()) info["fluxvla"] = json::parse(options_.extra_info_json);
  write_text(meta / "info.json", info.dump(4));
}

}  // namespace fluxvla::data::lerobot
