// LeRobot dataset metadata: meta/info.json of format v2.1 and v3.0 (formats/lerobot.md).
//
// DatasetInfo::load(root) parses and validates info.json: the codebase version (v2.x / v3.x),
// totals, fps, chunking, path templates and every feature's dtype, shape and names (a list, a
// dict of lists, or null), with camera shapes in HWC or CHW order detected from the names.
// Unknown keys are ignored (newer writers add some). Errors are FormatError naming the file and
// the key: `data/meta/info.json: features.action.shape: expected a list of ints, got "14"`.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "fluxvla/core/array.h"

namespace fluxvla::data::lerobot {

enum class FormatVersion { kV21, kV30 };

struct VideoFeatureInfo {
  int height = 0;
  int width = 0;
  int channels = 3;
  std::string codec;
  std::string pix_fmt;
  double fps = 0;
  bool is_depth_map = false;
  bool has_audio = false;
};

struct FeatureSpec {
  std::string key;
  std::string dtype;  // numpy name ("float32", ...), "string", "image" or "video"
  Shape shape;
  std::vector<std::string> names;  // flattened; empty when null
  std::optional<VideoFeatureInfo> video;
  bool channels_first = false;  // camera shape given as [C, H, W]

  bool is_video() const { return dtype == "video"; }
  bool is_image() const { return dtype == "image"; }
  bool is_camera() const { return is_video() || is_image(); }
  // Element dtype of numeric features; nullopt for string / image / video.
  std::optional<DType> numeric_dtype() const;
  // Camera height / width / channels whatever the shape order.
  int64_t height() const;
  int64_t width() const;
};

struct DatasetInfo {
  std::string codebase_version;  // as written, e.g. "v2.1"
  FormatVersion version = FormatVersion::kV21;
  std::optional<std::string> robot_type;
  int64_t total_episodes = 0;
  int64_t total_frames = 0;
  int64_t total_tasks = 0;
  int64_t chunks_size = 1000;
  double fps = 0;
  std::string data_path;                  // template
  std::optional<std::string> video_path;  // template; absent without video features
  std::vector<FeatureSpec> features;      // in info.json order

  // Loads <root>/meta/info.json. Throws IoError / FormatError naming the file and key.
  static DatasetInfo load(const std::filesystem::path& root);
  static DatasetInfo parse(const nlohmann::ordered_json& json, const std::string& file);

  // Throws FormatError listing the features when `key` is unknown.
  const FeatureSpec& feature(const std::string& key) const;
  bool has_feature(const std::string& key) const;
  std::vector<std::string> camera_keys() const;  // video and image features
  std::vector<std::string> video_keys() const;
};

// The five features LeRobot adds to every dataset (bookkeeping, not observations or actions).
inline constexpr const char* kDefaultFeatureKeys[] = {"timestamp", "frame_index", "episode_index", "index",
                                                      "task_index"};
bool is_default_feature(const std::string& key);

// Expands a Python format-string template as LeRobot writes them: `{name}` and `{name:03d}`.
// Throws FormatError naming `what` on an unknown or malformed placeholder.
std::string expand_template(const std::string& pattern, const std::map<std::string, std::string>& strings,
                            const std::map<std::string, int64_t>& ints, const std::string& what);

}  // namespace fluxvla::data::lerobot
