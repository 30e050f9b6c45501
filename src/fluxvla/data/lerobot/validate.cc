#include "fluxvla/data/lerobot/validate.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "fluxvla/core/error.h"
#include "fluxvla/data/lerobot/dataset.h"
#include "fluxvla/io/video_probe.h"

namespace fluxvla::data::lerobot {
namespace fs = std::filesystem;

ValidationReport validate_dataset(const fs::path& root, double tolerance_s) {
  ValidationReport report;
  auto problem = [&](std::string where, std::string what) {
    report.problems.push_back({std::move(where), std::move(what)});
  };
  std::unique_ptr<LeRobotDataset> ds;
  try {
    LeRobotDatasetOptions options;
    options.tolerance_s = tolerance_s;
    options.max_cached_episodes = 1;
    ds = LeRobotDataset::open(root, options);
  } catch (const Error& e) {
    problem((root / "meta").string(), e.what());
    return report;
  }
  const DatasetInfo& info = ds->info();
  std::vector<std::string> numeric;
  for (const auto& f : info.features) {
    if (f.numeric_dtype()) numeric.push_back(f.key);
  }
  for (const auto& [key, stats] : ds->stats()) {
    if (!info.has_feature(key)) {
      problem("meta statistics", fmt::format("statistics for '{}', which is not a feature", key));
      continue;
    }
    const FeatureSpec& f = info.feature(key);
    const int64_t want = f.is_camera() ? 3 : shape_numel(f.shape);
    if (shape_numel(stats.shape) != want) {
      problem("meta statistics", fmt::format("'{}' statistics have {} values, the feature needs {}", key,
                                             shape_numel(stats.shape), want));
    }
  }
  // Statistics drive normalization: every numeric feature but the bookkeeping ones needs them.
  for (const auto& f : info.features) {
    if (f.numeric_dtype() && !is_default_feature(f.key) && !ds->stats().count(f.key)) {
      problem("meta statistics", fmt::format("no statistics for '{}'", f.key));
    }
  }
  for (const Episode& e : ds->index().episodes()) {
    ++report.episodes_checked;
    const std::string where = fmt::format("episode {} ({})", e.episode_index, e.data_file.string());
    std::vector<double> timestamps;
    if (!fs::exists(root / e.data_file)) {
      problem(where, "data file is missing");
    } else {
      try {
        const int64_t first[1] = {0};
        ds->frames(e.episode_index, first, numeric);  // loads and checks the whole episode table
        std::vector<int64_t> all(e.length);
        for (int64_t i = 0; i < e.length; ++i) all[i] = i;
        const Sample rows = ds->frames(e.episode_index, all, {"timestamp"});
        const Array& ts = rows.array("timestamp");
        for (int64_t i = 0; i < e.length; ++i) timestamps.push_back(ts.value_as_double(i));
        report.frames_checked += e.length;
      } catch (const Error& err) {
        problem(where, err.what());
      }
    }
    for (const auto& [key, seg] : e.videos) {
      ++report.videos_checked;
      const std::string vwhere =
          fmt::format("episode {} camera '{}' ({})", e.episode_index, key, seg.file.string());
      if (!fs::exists(root / seg.file)) {
        problem(vwhere, "video file is missing");
        continue;
      }
      try {
        const io::MediaFileInfo media = io::probe_video(root / seg.file, true);
        const io::MediaStreamInfo* video = nullptr;
        for (const auto& s : media.streams) {
          if (s.type == "video") {
            video = &s;
            break;
          }
        }
        if (video == nullptr) {
          problem(vwhere, "no video stream");
          continue;
        }
        const FeatureSpec& f = info.feature(key);
        if (video->width != f.width() || video->height != f.height()) {
          problem(vwhere, fmt::format("video is {}x{}, the feature says {}x{}", video->width, video->height,
                                      f.width(), f.height()));
        }
        if (timestamps.empty()) {
          for (int64_t i = 0; i < e.length; ++i) timestamps.push_back(static_cast<double>(i) / info.fps);
        }
        int64_t missing = 0;
        double first_missing = 0, nearest_of_first = 0;
        for (const double t : timestamps) {
          const double q = seg.from_timestamp_s + t;
          const auto& v = video->timestamps_s;
          auto it = std::lower_bound(v.begin(), v.end(), q);
          double best = INFINITY;
          if (it != v.end()) best = *it;
          if (it != v.begin() && std::abs(*(it - 1) - q) < std::abs(best - q)) best = *(it - 1);
          if (!(std::abs(best - q) <= tolerance_s)) {
            if (missing == 0) first_missing = q, nearest_of_first = best;
            ++missing;
          }
        }
        if (missing > 0) {
          problem(
              vwhere,
              fmt::format(
                  "{} of {} frames have no video frame within {} s (first: t = {:.6f} s, nearest {:.6f} s; "
                  "the file has {} frames)",
                  missing, timestamps.size(), tolerance_s, first_missing, nearest_of_first,
                  video->num_frames));
        }
      } catch (const Error& err) {
        problem(vwhere, err.what());
      }
    }
  }
  return report;
}

}  // namespace fluxvla::data::lerobot
