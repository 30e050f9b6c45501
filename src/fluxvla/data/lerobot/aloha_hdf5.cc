#include "fluxvla/data/lerobot/aloha_hdf5.h"

#include <fmt/format.h>

#include <cstring>
#include <nlohmann/json.hpp>

#include "fluxvla/core/config_io.h"
#include "fluxvla/core/error.h"
#include "fluxvla/core/options.h"
#include "fluxvla/io/hdf5_file.h"
#include "fluxvla/io/jpeg.h"

namespace fluxvla::data::lerobot {
namespace fs = std::filesystem;
namespace {

struct NumericField {
  std::string feature;
  std::string dataset;
};

std::vector<NumericField> numeric_fields(const AlohaHdf5Mapping& m) {
  std::vector<NumericField> out = {{"observation.state", m.state}, {"action", m.action}};
  if (m.velocity) out.push_back({"observation.velocity", *m.velocity});
  if (m.effort) out.push_back({"observation.effort", *m.effort});
  if (m.ee_pose) out.push_back({"observation.ee_pose", *m.ee_pose});
  return out;
}

std::map<std::string, std::string> cameras_of(const io::Hdf5File& file, const AlohaHdf5Mapping& m) {
  if (!m.cameras.empty()) return m.cameras;
  std::map<std::string, std::string> out;
  if (!file.exists(m.images_group)) return out;
  for (const auto& name : file.list(m.images_group)) out[name] = m.images_group + "/" + name;
  return out;
}

Array as_float32(const Array& a) { return a.dtype() == DType::kFloat32 ? a : a.to(DType::kFloat32); }

// Camera frames of one episode as uint8 [T, H, W, 3], decoding JPEG-compressed rows.
Array camera_frames(const io::Hdf5File& file, const std::string& dataset, int64_t camera_position,
                    int64_t rows) {
  const Array raw = file.read(dataset);
  const std::string what = fmt::format("{}: {}", file.path(), dataset);
  if (raw.dtype() != DType::kUInt8)
    throw FormatError(fmt::format("{}: camera data must be uint8, got {}", what, raw.describe()));
  if (raw.dim(0) != rows) {
    throw FormatError(fmt::format("{}: {} frames, the state has {} rows", what, raw.dim(0), rows));
  }
  if (raw.ndim() == 4 && raw.dim(3) == 3) return raw;
  if (raw.ndim() != 2)
    throw FormatError(fmt::format("{}: expected [T, H, W, 3] frames or [T, bytes] JPEG rows, got {}", what,
                                  raw.describe()));
  std::optional<Array> lengths;
  if (file.exists("/compress_len")) lengths = file.read("/compress_len").to(DType::kInt64);
  const int64_t width = raw.dim(1);
  Array out;
  for (int64_t t = 0; t < rows; ++t) {
    int64_t n = width;
    if (lengths && lengths->ndim() == 2 && camera_position < lengths->dim(0) && t < lengths->dim(1)) {
      n = std::min(width, lengths->span<int64_t>()[camera_position * lengths->dim(1) + t]);
    }
    const auto bytes = raw.span<uint8_t>().subspan(t * width, n);
    const Array img =
        with_context(fmt::format("{} frame {}", what, t), [&] { return io::decode_jpeg(bytes); });
    if (t == 0) out = Array::zeros(DType::kUInt8, {rows, img.dim(0), img.dim(1), 3});
    if (img.nbytes() * rows != out.nbytes())
      throw FormatError(fmt::format("{} frame {}: size changes within the episode", what, t));
    std::memcpy(static_cast<uint8_t*>(out.raw_mutable()) + t * img.nbytes(), img.raw(), img.nbytes());
  }
  return out;
}

}  // namespace

void AlohaHdf5Mapping::validate() const {
  if (task.empty()) throw ConfigError("task: must be a non-empty instruction");
  if (fps <= 0) throw ConfigError(fmt::format("fps = {}: must be > 0", fps));
}

AlohaHdf5Mapping load_aloha_mapping(const fs::path& yaml) {
  const ConfigValue config = load_yaml_file(yaml.string());
  return parse_options<AlohaHdf5Mapping>(config, yaml.string(), ParseContext{});
}

void convert_aloha_hdf5(const std::vector<fs::path>& episodes, const fs::path& out,
                        const AlohaHdf5Mapping& mapping, LeRobotWriterOptions options) {
  mapping.validate();
  if (episodes.empty()) throw InvalidArgument("convert_aloha_hdf5: no episode files");
  const std::vector<NumericField> fields = numeric_fields(mapping);
  // Feature layout from the first episode.
  std::vector<FeatureSpec> features;
  std::map<std::string, std::string> cameras;
  {
    const io::Hdf5File first(episodes.front());
    for (const auto& f : fields) {
      if (!first.exists(f.dataset)) {
        throw FormatError(
            fmt::format("{}: no dataset '{}' (mapped to {})", first.path(), f.dataset, f.feature));
      }
      const Shape s = first.shape(f.dataset);
      if (s.size() != 2)
        throw FormatError(
            fmt::format("{}: '{}' must be [T, D], got {}", first.path(), f.dataset, shape_to_string(s)));
      FeatureSpec spec;
      spec.key = f.feature;
      spec.dtype = "float32";
      spec.shape = {s[1]};
      if (static_cast<int64_t>(mapping.joint_names.size()) == s[1] && f.feature != "observation.ee_pose") {
        spec.names = mapping.joint_names;
      }
      features.push_back(spec);
    }
    cameras = cameras_of(first, mapping);
    const int64_t rows = first.shape(mapping.state)[0];
    int64_t position = 0;
    for (const auto& [name, dataset] : cameras) {
      if (!first.exists(dataset))
        throw FormatError(fmt::format("{}: no camera dataset '{}'", first.path(), dataset));
      const Array frame = camera_frames(first, dataset, position++, rows).slice(0, 1);
      FeatureSpec spec;
      spec.key = "observation.images." + name;
      spec.dtype = "video";
      spec.shape = {frame.dim(1), frame.dim(2), 3};
      features.push_back(spec);
    }
  }
  nlohmann::ordered_json conventions;
  conventions["source"] = "aloha_hdf5";
  conventions["camera_names"] = nlohmann::ordered_json::array();
  for (const auto& [name, dataset] : cameras) conventions["camera_names"].push_back(name);
  conventions["arm_order"] = mapping.arm_order;
  conventions["joint_names"] = mapping.joint_names;
  conventions["gripper"] = mapping.gripper;
  conventions["fps"] = mapping.fps;
  options.fps = mapping.fps;
  options.robot_type = mapping.robot_type;
  options.extra_info_json = conventions.dump();
  auto writer = LeRobotDatasetWriter::create(out, features, options);
  for (const fs::path& path : episodes) {
    const io::Hdf5File file(path);
    if (!file.exists(mapping.state))
      throw FormatError(fmt::format("{}: no dataset '{}' (observation.state)", file.path(), mapping.state));
    const int64_t rows = file.shape(mapping.state)[0];
    std::vector<Array> numeric;
    for (size_t i = 0; i < fields.size(); ++i) {
      if (!file.exists(fields[i].dataset)) {
        throw FormatError(
            fmt::format("{}: no dataset '{}' ({})", file.path(), fields[i].dataset, fields[i].feature));
      }
      const Array a = as_float32(file.read(fields[i].dataset));
      if (a.ndim() != 2 || a.dim(0) != rows || a.dim(1) != features[i].shape[0]) {
        throw FormatError(fmt::format(
            "{}: '{}' ({}) is {}, expected [{}, {}] like the state and the first episode", file.path(),
            fields[i].dataset, fields[i].feature, a.describe(), rows, features[i].shape[0]));
      }
      numeric.push_back(a);
    }
    std::vector<Array> frames;
    int64_t position = 0;
    for (const auto& [name, dataset] : cameras) {
      if (!file.exists(dataset))
        throw FormatError(fmt::format("{}: no camera dataset '{}'", file.path(), dataset));
      Array f = camera_frames(file, dataset, position++, rows);
      const FeatureSpec& spec = features[fields.size() + frames.size()];
      if (f.dim(1) != spec.shape[0] || f.dim(2) != spec.shape[1]) {
        throw FormatError(fmt::format("{}: camera '{}' is {}x{}, the first episode's is {}x{}", file.path(),
                                      name, f.dim(2), f.dim(1), spec.shape[1], spec.shape[0]));
      }
      frames.push_back(std::move(f));
    }
    for (int64_t t = 0; t < rows; ++t) {
      Sample s;
      for (size_t i = 0; i < fields.size(); ++i)
        s.set(fields[i].feature, numeric[i].slice(t, t + 1).reshape({numeric[i].dim(1)}));
      for (size_t c = 0; c < frames.size(); ++c) {
        s.set(features[fields.size() + c].key,
              frames[c].slice(t, t + 1).reshape({frames[c].dim(1), frames[c].dim(2), 3}));
      }
      s.set("task", mapping.task);
      writer->add_frame(s);
    }
    with_context(path.string(), [&] { writer->save_episode(); });
  }
}

}  // namespace fluxvla::data::lerobot
