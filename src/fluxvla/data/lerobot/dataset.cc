#include "fluxvla/data/lerobot/dataset.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstring>

#include "fluxvla/core/error.h"
#include "fluxvla/io/parquet/reader.h"
#include "fluxvla/io/png.h"

namespace fluxvla::data::lerobot {
namespace {

using io::parquet::ColumnData;
using io::parquet::ParquetReader;

// Bytes of one row of a numeric column (its element count * dtype size).
size_t row_width(const FeatureSpec& f, DType dtype) {
  return static_cast<size_t>(shape_numel(f.shape)) * dtype_size(dtype);
}

}  // namespace

// One episode's decoded columns: per feature the values of its rows, contiguous.
struct LeRobotDataset::EpisodeTable {
  std::map<std::string, Array> columns;      // [length, ...feature shape]
  std::map<std::string, ColumnData> images;  // image features: the `<key>.bytes` leaf (PNG files)
  int64_t image_row_skip = 0;                // rows before the episode in those columns
  std::vector<double> timestamps;            // seconds, per frame
  std::vector<int64_t> task_index;
};

std::unique_ptr<LeRobotDataset> LeRobotDataset::open(const std::filesystem::path& root,
                                                     LeRobotDatasetOptions options) {
  std::unique_ptr<LeRobotDataset> d(new LeRobotDataset());
  d->root_ = root;
  d->options_ = options;
  d->info_ = DatasetInfo::load(root);
  if (options.expected_version && d->info_.codebase_version != *options.expected_version) {
    throw FormatError(fmt::format("{}: dataset version is {}, the config expects {}",
                                  (root / "meta" / "info.json").string(), d->info_.codebase_version,
                                  *options.expected_version));
  }
  d->index_ = EpisodeIndex::load(root, d->info_);
  d->stats_ = load_stats(root, d->info_);
  if (d->options_.max_cached_episodes == 0) {
    const bool images = std::any_of(d->info_.features.begin(), d->info_.features.end(),
                                    [](const FeatureSpec& f) { return f.is_image(); });
    d->options_.max_cached_episodes = images ? 64 : std::max<size_t>(64, d->index_.episodes().size());
  }
  io::VideoDecoderOptions decoder;
  decoder.tolerance_s = options.tolerance_s;
  d->videos_ = std::make_unique<io::VideoDecoderCache>(std::max<size_t>(1, options.max_open_videos), decoder);
  return d;
}

std::vector<std::string> LeRobotDataset::resolve_keys(const std::vector<std::string>& keys) const {
  if (!keys.empty()) {
    for (const auto& k : keys) {
      if (k != "task") info_.feature(k);  // throws with a hint for unknown keys
    }
    return keys;
  }
  std::vector<std::string> out;
  for (const auto& f : info_.features) out.push_back(f.key);
  out.push_back("task");
  return out;
}

const LeRobotDataset::EpisodeTable& LeRobotDataset::table(const Episode& episode,
                                                          const std::vector<std::string>& requested) {
  std::vector<std::string> keys = requested;
  for (auto it = tables_.begin(); it != tables_.end(); ++it) {
    if (it->first != episode.episode_index) continue;
    bool complete = true;
    for (const auto& k : keys) {
      if (k == "task" || !info_.has_feature(k)) continue;
      const FeatureSpec& f = info_.feature(k);
      if (f.numeric_dtype() && !it->second->columns.count(k)) complete = false;
      if (f.is_image() && !it->second->images.count(k)) complete = false;
    }
    if (complete) {
      tables_.splice(tables_.begin(), tables_, it);
      return *tables_.front().second;
    }
    // Re-read with the union of the cached and the requested columns, so callers that ask for
    // columns one at a time (a source's windows) read the file once per new column, not once
    // per call.
    for (const auto& [k, _] : it->second->columns) keys.push_back(k);
    for (const auto& [k, _] : it->second->images) keys.push_back(k);
    tables_.erase(it);
    break;
  }
  const std::filesystem::path file = root_ / episode.data_file;
  auto table = std::make_shared<EpisodeTable>();
  with_context(fmt::format("episode {} ({})", episode.episode_index, file.string()), [&] {
    const auto reader = ParquetReader::open(file.string());
    // Row groups overlapping the episode's rows.
    std::vector<int> groups;
    int64_t group_start = 0, first_row = -1;
    for (int g = 0; g < reader->num_row_groups(); ++g) {
      const int64_t n = reader->row_group_num_rows(g);
      if (group_start + n > episode.data_row_offset &&
          group_start < episode.data_row_offset + episode.length) {
        groups.push_back(g);
        if (first_row < 0) first_row = group_start;
      }
      group_start += n;
    }
    if (group_start < episode.data_row_offset + episode.length) {
      throw FormatError(fmt::format("the file has {} rows, the episode needs rows [{}, {})", group_start,
                                    episode.data_row_offset, episode.data_row_offset + episode.length));
    }
    const int64_t skip = episode.data_row_offset - first_row;
    std::vector<std::string> wanted = {"timestamp", "episode_index", "frame_index", "index", "task_index"};
    for (const auto& k : keys) {
      if (k != "task" && info_.feature(k).numeric_dtype()) wanted.push_back(k);
    }
    table->image_row_skip = skip;
    for (const auto& k : keys) {
      if (k != "task" && info_.feature(k).is_image())
        table->images[k] = reader->read_column(k + ".bytes", groups);
    }
    for (const auto& key : wanted) {
      if (table->columns.count(key) || !info_.has_feature(key)) continue;
      const FeatureSpec& f = info_.feature(key);
      const ColumnData c = reader->read_column(key, groups);
      Array values = c.fixed_shape_values();
      const DType dtype = values.dtype();
      const int64_t elements = shape_numel(f.shape);
      if (values.numel() != c.num_rows * elements) {
        throw FormatError(fmt::format("column '{}' has {} values per row, the feature shape {} needs {}", key,
                                      c.num_rows ? values.numel() / c.num_rows : 0, shape_to_string(f.shape),
                                      elements));
      }
      Shape shape{episode.length};
      if (!(f.shape.size() == 1 && f.shape[0] == 1))
        shape.insert(shape.end(), f.shape.begin(), f.shape.end());
      Array rows = Array::zeros(dtype, shape);
      std::memcpy(rows.raw_mutable(), static_cast<const uint8_t*>(values.raw()) + skip * row_width(f, dtype),
                  rows.nbytes());
      table->columns[key] = rows;
    }
    // Provenance checks: the rows are this episode's, in order.
    const Array& ep = table->columns.at("episode_index");
    const Array& fi = table->columns.at("frame_index");
    const Array& gi = table->columns.at("index");
    for (int64_t r = 0; r < episode.length; ++r) {
      if (ep.value_as_double(r) != episode.episode_index || fi.value_as_double(r) != r ||
          gi.value_as_double(r) != episode.from_index + r) {
        throw FormatError(
            fmt::format("row {} holds episode {} frame {} index {}; expected episode {} frame {} index {}",
                        episode.data_row_offset + r, ep.value_as_double(r), fi.value_as_double(r),
                        gi.value_as_double(r), episode.episode_index, r, episode.from_index + r));
      }
    }
    const Array& ts = table->columns.at("timestamp");
    table->timestamps.resize(episode.length);
    for (int64_t r = 0; r < episode.length; ++r) table->timestamps[r] = ts.value_as_double(r);
    if (options_.check_timestamps) {
      const double dt = 1.0 / info_.fps;
      for (int64_t r = 1; r < episode.length; ++r) {
        const double gap = table->timestamps[r] - table->timestamps[r - 1];
        // float32 timestamps carry ~1e-7 relative error; LeRobot compares with tolerance_s too.
        if (std::abs(gap - dt) > options_.tolerance_s + 1e-6 * std::abs(table->timestamps[r])) {
          throw FormatError(
              fmt::format("timestamps of frames {} and {} differ by {:.6f} s, expected 1/fps = {:.6f} s "
                          "(tolerance {} s; a dataset recorded with wall-clock timestamps reads with a "
                          "larger tolerance: --tolerance-s on the dataset commands, data.dataset.tolerance_s "
                          "in a config)",
                          r - 1, r, gap, dt, options_.tolerance_s));
        }
      }
    }
    if (info_.has_feature("task_index")) {
      const Array& t = table->columns.at("task_index");
      for (int64_t r = 0; r < episode.length; ++r)
        table->task_index.push_back(static_cast<int64_t>(t.value_as_double(r)));
    }
  });
  tables_.emplace_front(episode.episode_index, table);
  while (tables_.size() > std::max<size_t>(1, options_.max_cached_episodes)) tables_.pop_back();
  return *table;
}

Sample LeRobotDataset::frame(int64_t global_index, const std::vector<std::string>& keys) {
  int64_t frame_index = 0;
  const Episode& e = index_.episode_of_frame(global_index, &frame_index);
  return frame(e.episode_index, frame_index, keys);
}

Sample LeRobotDataset::frame(int64_t episode_index, int64_t frame_index,
                             const std::vector<std::string>& keys) {
  const int64_t indices[1] = {frame_index};
  Sample stacked = frames(episode_index, indices, keys);
  Sample out;
  for (const auto& [key, value] : stacked) {
    if (const auto* a = std::get_if<Array>(&value)) {
      Shape shape(a->shape().begin() + 1, a->shape().end());
      out.set(key, a->reshape(shape));
    } else if (const auto* s = std::get_if<std::vector<std::string>>(&value)) {
      out.set(key, s->at(0));
    } else {
      out.set(key, value);
    }
  }
  return out;
}

Sample LeRobotDataset::frames(int64_t episode_index, std::span<const int64_t> frame_indices,
                              const std::vector<std::string>& keys) {
  const Episode& e = index_.episode(episode_index);
  for (const int64_t f : frame_indices) {
    if (f < 0 || f >= e.length) {
      throw InvalidArgument(
          fmt::format("episode {}: frame {} out of range [0, {})", episode_index, f, e.length));
    }
  }
  const std::vector<std::string> wanted = resolve_keys(keys);
  const EpisodeTable& t = table(e, wanted);
  const int64_t n = static_cast<int64_t>(frame_indices.size());
  Sample out;
  for (const auto& key : wanted) {
    if (key == "task") {
      std::vector<std::string> tasks;
      for (const int64_t f : frame_indices) {
        const int64_t ti = t.task_index.empty() ? -1 : t.task_index[f];
        if (ti >= 0 && ti < static_cast<int64_t>(index_.tasks().size())) {
          tasks.push_back(index_.tasks()[ti]);
        } else {
          tasks.push_back(e.tasks.empty() ? "" : e.tasks[0]);
        }
      }
      out.set("task", tasks);
      continue;
    }
    const FeatureSpec& f = info_.feature(key);
    if (f.is_video()) {
      const CameraSegment& seg = e.videos.at(key);
      std::vector<double> times;
      for (const int64_t i : frame_indices) times.push_back(seg.from_timestamp_s + t.timestamps[i]);
      out.set(key, with_context(fmt::format("episode {} camera '{}'", episode_index, key),
                                [&] { return videos_->decode_at(root_ / seg.file, times); }));
      continue;
    }
    if (f.is_image()) {
      const ColumnData& bytes = t.images.at(key);
      Array stacked;
      for (int64_t i = 0; i < n; ++i) {
        const int64_t row = t.image_row_skip + frame_indices[i];
        const std::string_view png = bytes.bytes_at(row);
        const Array img = io::decode_png(
            {reinterpret_cast<const uint8_t*>(png.data()), png.size()},
            fmt::format("episode {} frame {} image '{}'", episode_index, frame_indices[i], key));
        if (i == 0) stacked = Array::uninitialized(DType::kUInt8, {n, img.dim(0), img.dim(1), 3});
        if (img.nbytes() * n != stacked.nbytes()) {
          throw FormatError(fmt::format("episode {} image '{}': frame {} has another size", episode_index,
                                        key, frame_indices[i]));
        }
        std::memcpy(static_cast<uint8_t*>(stacked.raw_mutable()) + i * img.nbytes(), img.raw(), img.nbytes());
      }
      out.set(key, stacked);
      continue;
    }
    const Array& column = t.columns.at(key);
    Shape shape = column.shape();
    shape[0] = n;
    Array rows = Array::uninitialized(column.dtype(), shape);  // every row copied below
    const size_t width = column.nbytes() / static_cast<size_t>(e.length);
    for (int64_t i = 0; i < n; ++i) {
      std::memcpy(static_cast<uint8_t*>(rows.raw_mutable()) + i * width,
                  static_cast<const uint8_t*>(column.raw()) + frame_indices[i] * width, width);
    }
    out.set(key, rows);
  }
  return out;
}

}  // namespace fluxvla::data::lerobot
