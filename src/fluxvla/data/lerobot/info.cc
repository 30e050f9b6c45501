#include "fluxvla/data/lerobot/info.h"

#include <fmt/format.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "fluxvla/core/error.h"
#include "fluxvla/core/text.h"

namespace fluxvla::data::lerobot {
namespace {

using json = nlohmann::ordered_json;  // keeps info.json key order (features order matters)

[[noreturn]] void fail(const std::string& file, const std::string& key, const std::string& what) {
  throw FormatError(fmt::format("{}: {}: {}", file, key, what));
}

std::string short_dump(const json& v) {
  std::string s = v.dump();
  return s.size() > 60 ? s.substr(0, 57) + "..." : s;
}

const json& require(const json& obj, const std::string& key, const std::string& file,
                    const std::string& path) {
  if (!obj.is_object() || !obj.contains(key))
    fail(file, path.empty() ? key : path + "." + key, "required key is missing");
  return obj.at(key);
}

int64_t get_int(const json& obj, const std::string& key, const std::string& file,
                const std::string& path = "") {
  const json& v = require(obj, key, file, path);
  if (!v.is_number_integer())
    fail(file, path.empty() ? key : path + "." + key, "expected an integer, got " + short_dump(v));
  return v.get<int64_t>();
}

std::string get_string(const json& obj, const std::string& key, const std::string& file,
                       const std::string& path = "") {
  const json& v = require(obj, key, file, path);
  if (!v.is_string())
    fail(file, path.empty() ? key : path + "." + key, "expected a string, got " + short_dump(v));
  return v.get<std::string>();
}

bool is_known_dtype(const std::string& d) {
  static const char* kKnown[] = {"bool",  "uint8",   "int8",    "int16",   "int32",
                                 "int64", "float16", "float32", "float64", "string",
                                 "image", "video",   "uint16",  "uint32",  "uint64"};
  for (const char* k : kKnown) {
    if (d == k) return true;
  }
  return false;
}

void flatten_names(const json& names, std::vector<std::string>* out) {
  if (names.is_string()) {
    out->push_back(names.get<std::string>());
  } else if (names.is_array()) {
    for (const auto& n : names) flatten_names(n, out);
  } else if (names.is_object()) {
    for (const auto& [k, v] : names.items()) flatten_names(v, out);
  }
}

FeatureSpec parse_feature(const std::string& key, const json& f, const std::string& file) {
  const std::string path = "features." + key;
  if (!f.is_object()) fail(file, path, "expected an object, got " + short_dump(f));
  FeatureSpec spec;
  spec.key = key;
  spec.dtype = get_string(f, "dtype", file, path);
  if (!is_known_dtype(spec.dtype)) {
    fail(file, path + ".dtype",
         fmt::format("unknown dtype '{}' (expected a numpy name, string, image or video)", spec.dtype));
  }
  const json& shape = require(f, "shape", file, path);
  if (!shape.is_array()) fail(file, path + ".shape", "expected a list of ints, got " + short_dump(shape));
  for (const auto& d : shape) {
    if (!d.is_number_integer() || d.get<int64_t>() < 0) {
      fail(file, path + ".shape", "expected a list of non-negative ints, got " + short_dump(shape));
    }
    spec.shape.push_back(d.get<int64_t>());
  }
  if (f.contains("names") && !f.at("names").is_null()) {
    const json& names = f.at("names");
    if (!names.is_array() && !names.is_object()) {
      fail(file, path + ".names", "expected a list, a dict or null, got " + short_dump(names));
    }
    flatten_names(names, &spec.names);
  }
  if (spec.is_camera()) {
    if (spec.shape.size() != 3)
      fail(file, path + ".shape", "a camera feature needs 3 dimensions, got " + short_dump(shape));
    // Names say the order; without them, a leading 1 or 3 with larger trailing dims means CHW.
    if (spec.names.size() == 3 &&
        (spec.names[0] == "channels" || spec.names[0] == "channel" || spec.names[0] == "c")) {
      spec.channels_first = true;
    } else if (spec.names.empty()) {
      spec.channels_first =
          (spec.shape[0] == 3 || spec.shape[0] == 1) && spec.shape[2] != 3 && spec.shape[2] != 1;
    }
  }
  if (spec.is_video()) {
    VideoFeatureInfo video;
    video.height = static_cast<int>(spec.height());
    video.width = static_cast<int>(spec.width());
    if (f.contains("info") && f.at("info").is_object()) {
      const json& info = f.at("info");
      auto num = [&](const char* k, double fallback) {
        return info.contains(k) && info.at(k).is_number() ? info.at(k).get<double>() : fallback;
      };
      auto str = [&](const char* k) {
        return info.contains(k) && info.at(k).is_string() ? info.at(k).get<std::string>() : "";
      };
      video.height = static_cast<int>(num("video.height", video.height));
      video.width = static_cast<int>(num("video.width", video.width));
      video.channels = static_cast<int>(num("video.channels", 3));
      video.fps = num("video.fps", 0);
      video.codec = str("video.codec");
      video.pix_fmt = str("video.pix_fmt");
      video.is_depth_map = info.contains("video.is_depth_map") &&
                           info.at("video.is_depth_map").is_boolean() &&
                           info.at("video.is_depth_map").get<bool>();
      video.has_audio =
          info.contains("has_audio") && info.at("has_audio").is_boolean() && info.at("has_audio").get<bool>();
    }
    spec.video = video;
  }
  return spec;
}

}  // namespace

std::optional<DType> FeatureSpec::numeric_dtype() const {
  if (dtype == "uint16") return DType::kInt32;  // widened, as the Parquet reader does
  if (dtype == "uint32" || dtype == "uint64") return DType::kInt64;
  return dtype_from_name(dtype);
}

int64_t FeatureSpec::height() const { return shape.size() == 3 ? (channels_first ? shape[1] : shape[0]) : 0; }
int64_t FeatureSpec::width() const { return shape.size() == 3 ? (channels_first ? shape[2] : shape[1]) : 0; }

DatasetInfo DatasetInfo::load(const std::filesystem::path& root) {
  const std::filesystem::path path = root / "meta" / "info.json";
  std::ifstream in(path);
  if (!in) {
    throw IoError(
        fmt::format("{}: cannot open (is '{}' a LeRobot dataset root?)", path.string(), root.string()));
  }
  std::stringstream buffer;
  buffer << in.rdbuf();
  json j;
  try {
    j = json::parse(buffer.str());
  } catch (const json::parse_error& e) {
    throw FormatError(fmt::format("{}: invalid JSON: {}", path.string(), e.what()));
  }
  return parse(j, path.string());
}

DatasetInfo DatasetInfo::parse(const json& j, const std::string& file) {
  if (!j.is_object()) throw FormatError(file + ": expected a JSON object");
  DatasetInfo info;
  info.codebase_version = get_string(j, "codebase_version", file);
  if (info.codebase_version.rfind("v2.", 0) == 0) {
    if (info.codebase_version == "v2.0") {
      fail(file, "codebase_version",
           "v2.0 datasets (meta/stats.json, no episodes_stats.jsonl) are not supported; convert to v2.1 "
           "first");
    }
    info.version = FormatVersion::kV21;
  } else if (info.codebase_version.rfind("v3.", 0) == 0) {
    info.version = FormatVersion::kV30;
  } else {
    fail(file, "codebase_version",
         fmt::format("unsupported version '{}' (supported: v2.1, v3.0)", info.codebase_version));
  }
  if (j.contains("robot_type") && j.at("robot_type").is_string())
    info.robot_type = j.at("robot_type").get<std::string>();
  info.total_episodes = get_int(j, "total_episodes", file);
  info.total_frames = get_int(j, "total_frames", file);
  info.total_tasks = get_int(j, "total_tasks", file);
  info.chunks_size = get_int(j, "chunks_size", file);
  if (info.total_episodes < 0 || info.total_frames < 0 || info.total_tasks < 0)
    fail(file, "total_*", "negative total");
  if (info.chunks_size <= 0) fail(file, "chunks_size", fmt::format("must be > 0, got {}", info.chunks_size));
  const json& fps = require(j, "fps", file, "");
  if (!fps.is_number() || fps.get<double>() <= 0)
    fail(file, "fps", "expected a positive number, got " + short_dump(fps));
  info.fps = fps.get<double>();
  info.data_path = get_string(j, "data_path", file);
  if (j.contains("video_path") && j.at("video_path").is_string())
    info.video_path = j.at("video_path").get<std::string>();
  const json& features = require(j, "features", file, "");
  if (!features.is_object() || features.empty()) fail(file, "features", "expected a non-empty object");
  for (const auto& [key, f] : features.items()) info.features.push_back(parse_feature(key, f, file));
  if (!info.video_keys().empty() && !info.video_path) {
    fail(file, "video_path", "the dataset has video features but no video_path template");
  }
  return info;
}

const FeatureSpec& DatasetInfo::feature(const std::string& key) const {
  for (const auto& f : features) {
    if (f.key == key) return f;
  }
  std::vector<std::string> keys;
  for (const auto& f : features) keys.push_back(f.key);
  std::string message = fmt::format("dataset has no feature '{}'", key);
  if (auto hint = closest_match(key, keys)) message += fmt::format("; did you mean '{}'?", *hint);
  throw FormatError(message + "; features: " + join(keys));
}

bool DatasetInfo::has_feature(const std::string& key) const {
  for (const auto& f : features) {
    if (f.key == key) return true;
  }
  return false;
}

std::vector<std::string> DatasetInfo::camera_keys() const {
  std::vector<std::string> out;
  for (const auto& f : features) {
    if (f.is_camera()) out.push_back(f.key);
  }
  return out;
}

std::vector<std::string> DatasetInfo::video_keys() const {
  std::vector<std::string> out;
  for (const auto& f : features) {
    if (f.is_video()) out.push_back(f.key);
  }
  return out;
}

bool is_default_feature(const std::string& key) {
  for (const char* k : kDefaultFeatureKeys) {
    if (key == k) return true;
  }
  return false;
}

std::string expand_template(const std::string& pattern, const std::map<std::string, std::string>& strings,
                            const std::map<std::string, int64_t>& ints, const std::string& what) {
  std::string out;
  for (size_t i = 0; i < pattern.size(); ++i) {
    if (pattern[i] != '{') {
      out += pattern[i];
      continue;
    }
    const size_t close = pattern.find('}', i);
    if (close == std::string::npos)
      throw FormatError(fmt::format("{}: unbalanced '{{' in template '{}'", what, pattern));
    const std::string field = pattern.substr(i + 1, close - i - 1);
    const size_t colon = field.find(':');
    const std::string name = field.substr(0, colon);
    const std::string spec = colon == std::string::npos ? "" : field.substr(colon + 1);
    if (auto s = strings.find(name); s != strings.end() && spec.empty()) {
      out += s->second;
    } else if (auto n = ints.find(name); n != ints.end()) {
      if (spec.empty() || spec == "d") {
        out += std::to_string(n->second);
      } else if (spec.size() >= 3 && spec[0] == '0' && spec.back() == 'd') {
        const int width = std::stoi(spec.substr(1, spec.size() - 2));
        out += fmt::format("{:0{}d}", n->second, width);
      } else {
        throw FormatError(fmt::format("{}: unsupported format '{}' in template '{}'", what, field, pattern));
      }
    } else {
      throw FormatError(
          fmt::format("{}: unknown placeholder '{{{}}}' in template '{}'", what, name, pattern));
    }
    i = close;
  }
  return out;
}

}  // namespace fluxvla::data::lerobot
