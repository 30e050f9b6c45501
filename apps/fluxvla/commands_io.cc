// `fluxvla io inspect FILE [--rows N] [--columns a,b] [--json]`: what a data or weight file holds.
// Dispatches by content (magic bytes), then by name: Parquet (inspect_parquet, io_inspect.h),
// safetensors (file, sharded index or checkpoint directory), npy, mp4/mkv video, JPEG.
//
// Values: with --rows N the first N rows (entries along dimension 0) of each tensor / array are
// printed; JSON gives them as a flat "values" list plus "values_shape". NaN and infinities are
// the strings "nan", "inf", "-inf" (JSON has no such numbers). For video, JSON always lists
// every frame timestamp; text prints the first N with --rows.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <string>

#include <fmt/format.h>

#include "commands.h"
#include "fluxvla/core/error.h"
#include "fluxvla/io/jpeg.h"
#include "fluxvla/io/mapped_file.h"
#include "fluxvla/io/npy.h"
#include "fluxvla/io/safetensors.h"
#include "fluxvla/io/safetensors_checkpoint.h"
#include "fluxvla/io/video_probe.h"
#include "io_inspect.h"

namespace fluxvla::app {
namespace {

namespace fs = std::filesystem;
using nlohmann::ordered_json;

enum class FileKind { kParquet, kSafetensors, kCheckpoint, kNpy, kVideo, kJpeg };

FileKind detect_kind(const std::string& path) {
  if (fs::is_directory(path)) return FileKind::kCheckpoint;
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError(fmt::format("cannot open '{}': {}", path, std::strerror(errno)));
  char head[16] = {0};
  in.read(head, sizeof(head));
  const auto n = static_cast<size_t>(in.gcount());
  const std::string_view magic(head, n);
  const std::string ext = fs::path(path).extension().string();
  if (magic.substr(0, 4) == "PAR1") return FileKind::kParquet;
  if (magic.substr(0, 6) == "\x93NUMPY") return FileKind::kNpy;
  if (n >= 8 && magic.substr(4, 4) == "ftyp") return FileKind::kVideo;
  if (magic.substr(0, 4) == "\x1a\x45\xdf\xa3") return FileKind::kVideo;  // Matroska / WebM
  if (magic.substr(0, 3) == "\xff\xd8\xff") return FileKind::kJpeg;
  if (ext == ".safetensors" || (n >= 9 && head[8] == '{')) return FileKind::kSafetensors;
  if (ext == ".json") return FileKind::kCheckpoint;
  if (ext == ".parquet") return FileKind::kParquet;  // let the Parquet reader explain what is wrong
  if (ext == ".mp4" || ext == ".mkv" || ext == ".webm") return FileKind::kVideo;
  throw FormatError(fmt::format(
      "{}: unrecognized file type (expected Parquet, safetensors, a *.index.json, npy, mp4/mkv or JPEG)",
      path));
}

ordered_json number_json(double v) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  return v;
}

ordered_json element_json(const Array& a, int64_t i) {
  switch (a.dtype()) {
    case DType::kBool: return static_cast<const uint8_t*>(a.raw())[i] != 0;
    case DType::kUInt8: return static_cast<const uint8_t*>(a.raw())[i];
    case DType::kInt8: return static_cast<const int8_t*>(a.raw())[i];
    case DType::kInt16: return static_cast<const int16_t*>(a.raw())[i];
    case DType::kInt32: return static_cast<const int32_t*>(a.raw())[i];
    case DType::kInt64: return static_cast<const int64_t*>(a.raw())[i];
    default: return number_json(a.value_as_double(i));
  }
}

std::string element_text(const Array& a, int64_t i) {
  const ordered_json v = element_json(a, i);
  if (v.is_string()) return v.get<std::string>();
  if (v.is_number_float()) return fmt::format("{}", v.get<double>());
  return v.dump();
}

// The first `rows` rows of `a` (a 0-d array is one row).
int64_t rows_shown(const Array& a, int64_t rows) {
  if (rows <= 0) return 0;
  if (a.ndim() == 0) return 1;
  return std::min<int64_t>(rows, a.dim(0));
}

void add_values(const Array& a, int64_t rows, ordered_json* out) {
  const int64_t shown = rows_shown(a, rows);
  if (rows <= 0) return;
  Shape shape = a.shape();
  int64_t count = a.ndim() == 0 ? 1 : 0;
  if (a.ndim() > 0) {
    shape[0] = shown;
    count = shape_numel(shape);
  }
  ordered_json values = ordered_json::array();
  for (int64_t i = 0; i < count; ++i) values.push_back(element_json(a, i));
  (*out)["values_shape"] = shape;
  (*out)["values"] = std::move(values);
}

void print_values(const Array& a, int64_t rows) {
  const int64_t shown = rows_shown(a, rows);
  if (shown == 0) return;
  const int64_t row_size = a.ndim() <= 1 ? 1 : a.numel() / std::max<int64_t>(1, a.dim(0));
  for (int64_t r = 0; r < shown; ++r) {
    std::string line;
    for (int64_t j = 0; j < row_size && j < 64; ++j)
      line += (j ? " " : "") + element_text(a, r * row_size + j);
    if (row_size > 64) line += fmt::format(" ... ({} values)", row_size);
    std::printf("      [%lld] %s\n", static_cast<long long>(r), line.c_str());
  }
}

void print_json(const ordered_json& j) { std::printf("%s\n", j.dump(2).c_str()); }

std::set<std::string> column_filter(const InspectOptions& options) {
  return {options.columns.begin(), options.columns.end()};
}

void inspect_safetensors(const InspectOptions& options) {
  const io::SafetensorsFile file = io::SafetensorsFile::open(options.path);
  const std::set<std::string> wanted = column_filter(options);
  for (const auto& name : wanted) {
    if (!file.contains(name))
      throw InvalidArgument(fmt::format("{}: --columns: no tensor named '{}'", file.path(), name));
  }
  const auto selected = [&](const std::string& name) { return wanted.empty() || wanted.count(name) > 0; };
  const auto size = static_cast<int64_t>(fs::file_size(options.path));
  if (options.json) {
    ordered_json out;
    out["format"] = "safetensors";
    out["path"] = file.path();
    out["size_bytes"] = size;
    out["header_size"] = file.header_size();
    out["data_offset"] = file.data_offset();
    out["metadata"] = file.metadata();
    ordered_json tensors = ordered_json::array();
    for (const auto& t : file.tensors()) {
      if (!selected(t.name)) continue;
      ordered_json entry;
      entry["name"] = t.name;
      entry["dtype"] = std::string(io::safetensors_dtype_name(t.dtype));
      entry["shape"] = t.shape;
      entry["data_offsets"] = {t.begin, t.end};
      add_values(file.tensor(t.name), options.rows, &entry);
      tensors.push_back(std::move(entry));
    }
    out["tensors"] = std::move(tensors);
    print_json(out);
    return;
  }
  std::printf("safetensors %s\n  %lld bytes, header %llu bytes, data at byte %llu, %zu tensors\n",
              file.path().c_str(), static_cast<long long>(size),
              static_cast<unsigned long long>(file.header_size()),
              static_cast<unsigned long long>(file.data_offset()), file.tensors().size());
  if (!file.metadata().empty()) {
    std::printf("  metadata:\n");
    for (const auto& [k, v] : file.metadata()) std::printf("    %s: %s\n", k.c_str(), v.c_str());
  }
  std::printf("  tensors (data-offset order):\n");
  for (const auto& t : file.tensors()) {
    if (!selected(t.name)) continue;
    std::printf("    %-40s %-5s %-20s [%llu, %llu)\n", t.name.c_str(),
                std::string(io::safetensors_dtype_name(t.dtype)).c_str(), shape_to_string(t.shape).c_str(),
                static_cast<unsigned long long>(t.begin), static_cast<unsigned long long>(t.end));
    print_values(file.tensor(t.name), options.rows);
  }
}

void inspect_checkpoint(const InspectOptions& options) {
  const io::SafetensorsCheckpoint ckpt = io::SafetensorsCheckpoint::open(options.path);
  const std::set<std::string> wanted = column_filter(options);
  for (const auto& name : wanted) {
    if (!ckpt.contains(name))
      throw InvalidArgument(fmt::format("{}: --columns: no tensor named '{}'", ckpt.path(), name));
  }
  if (options.json) {
    ordered_json out;
    out["format"] = "safetensors-checkpoint";
    out["path"] = ckpt.path();
    out["index_metadata"] = ordered_json::parse(ckpt.index_metadata_json());
    ordered_json shards = ordered_json::array();
    for (const auto& s : ckpt.shards()) shards.push_back(s.path());
    out["shards"] = std::move(shards);
    ordered_json tensors = ordered_json::array();
    for (const auto& name : ckpt.tensor_names()) {
      if (!wanted.empty() && !wanted.count(name)) continue;
      const auto& t = ckpt.info(name);
      ordered_json entry;
      entry["name"] = name;
      entry["shard"] = fs::path(ckpt.shard_of(name)).filename().string();
      entry["dtype"] = std::string(io::safetensors_dtype_name(t.dtype));
      entry["shape"] = t.shape;
      entry["data_offsets"] = {t.begin, t.end};
      add_values(ckpt.tensor(name), options.rows, &entry);
      tensors.push_back(std::move(entry));
    }
    out["tensors"] = std::move(tensors);
    print_json(out);
    return;
  }
  std::printf("safetensors checkpoint %s\n  %zu shards, %zu tensors, index metadata %s\n",
              ckpt.path().c_str(), ckpt.shards().size(), ckpt.tensor_names().size(),
              ckpt.index_metadata_json().c_str());
  for (const auto& name : ckpt.tensor_names()) {
    if (!wanted.empty() && !wanted.count(name)) continue;
    const auto& t = ckpt.info(name);
    std::printf("    %-40s %-5s %-20s %s\n", name.c_str(),
                std::string(io::safetensors_dtype_name(t.dtype)).c_str(), shape_to_string(t.shape).c_str(),
                fs::path(ckpt.shard_of(name)).filename().c_str());
    print_values(ckpt.tensor(name), options.rows);
  }
}

void refuse_columns(const InspectOptions& options, const char* kind) {
  if (!options.columns.empty()) {
    throw InvalidArgument(
        fmt::format("{}: --columns applies to Parquet and safetensors, not {}", options.path, kind));
  }
}

void inspect_npy(const InspectOptions& options) {
  refuse_columns(options, "npy");
  const auto mapping = io::MappedFile::open(options.path);
  const io::NpyHeader h = io::parse_npy_header(mapping->bytes(), mapping->path());
  if (options.json) {
    ordered_json out;
    out["format"] = "npy";
    out["path"] = mapping->path();
    out["size_bytes"] = mapping->size();
    out["version"] = fmt::format("{}.{}", h.major_version, h.minor_version);
    out["descr"] = h.descr;
    out["dtype"] = std::string(dtype_name(h.dtype));
    out["fortran_order"] = h.fortran_order;
    out["shape"] = h.shape;
    out["data_offset"] = h.data_offset;
    if (options.rows > 0) add_values(io::decode_npy(mapping->bytes(), mapping->path()), options.rows, &out);
    print_json(out);
    return;
  }
  std::printf("npy %s\n  version %d.%d, descr '%s' (%s), fortran_order %s, shape %s, data at byte %zu\n",
              mapping->path().c_str(), h.major_version, h.minor_version, h.descr.c_str(),
              std::string(dtype_name(h.dtype)).c_str(), h.fortran_order ? "True" : "False",
              shape_to_string(h.shape).c_str(), h.data_offset);
  if (options.rows > 0) print_values(io::decode_npy(mapping->bytes(), mapping->path()), options.rows);
}

void inspect_video(const InspectOptions& options) {
  refuse_columns(options, "video");
  const io::MediaFileInfo info = io::probe_video(options.path, true);
  if (options.json) {
    ordered_json out;
    out["format"] = "video";
    out["path"] = info.path;
    out["container"] = info.format;
    out["size_bytes"] = info.size_bytes;
    out["duration_s"] = info.duration_s;
    ordered_json streams = ordered_json::array();
    for (const auto& s : info.streams) {
      ordered_json e;
      e["index"] = s.index;
      e["type"] = s.type;
      e["codec"] = s.codec;
      if (s.type == "video") {
        e["width"] = s.width;
        e["height"] = s.height;
        e["pix_fmt"] = s.pix_fmt;
        e["fps"] = s.fps;
      }
      e["time_base"] = fmt::format("{}/{}", s.time_base_num, s.time_base_den);
      e["num_frames"] = s.num_frames;
      e["num_keyframes"] = s.num_keyframes;
      e["start_s"] = s.start_s;
      e["end_s"] = s.end_s;
      e["timestamps_s"] = s.timestamps_s;
      streams.push_back(std::move(e));
    }
    out["streams"] = std::move(streams);
    print_json(out);
    return;
  }
  std::printf("video %s\n  container %s, %lld bytes, duration %.6f s, %zu streams\n", info.path.c_str(),
              info.format.c_str(), static_cast<long long>(info.size_bytes), info.duration_s,
              info.streams.size());
  for (const auto& s : info.streams) {
    std::printf("  stream %d: %s %s", s.index, s.type.c_str(), s.codec.c_str());
    if (s.type == "video") std::printf(" %dx%d %s %.6g fps", s.width, s.height, s.pix_fmt.c_str(), s.fps);
    std::printf(", time base %lld/%lld, %lld frames (%lld keyframes), pts %.6f .. %.6f s\n",
                static_cast<long long>(s.time_base_num), static_cast<long long>(s.time_base_den),
                static_cast<long long>(s.num_frames), static_cast<long long>(s.num_keyframes), s.start_s,
                s.end_s);
    const auto shown = std::min<int64_t>(options.rows, static_cast<int64_t>(s.timestamps_s.size()));
    for (int64_t i = 0; i < shown; ++i)
      std::printf("      [%lld] %.6f\n", static_cast<long long>(i), s.timestamps_s[i]);
  }
}

void inspect_jpeg(const InspectOptions& options) {
  refuse_columns(options, "JPEG");
  const auto mapping = io::MappedFile::open(options.path);
  const io::JpegInfo info = io::read_jpeg_info(mapping->bytes(), mapping->path());
  if (options.json) {
    ordered_json out;
    out["format"] = "jpeg";
    out["path"] = mapping->path();
    out["size_bytes"] = mapping->size();
    out["width"] = info.width;
    out["height"] = info.height;
    out["subsampling"] = std::string(io::chroma_subsampling_name(info.subsampling));
    out["colorspace"] = info.colorspace;
    print_json(out);
    return;
  }
  std::printf("jpeg %s\n  %dx%d, %s, subsampling %s, %zu bytes\n", mapping->path().c_str(), info.width,
              info.height, info.colorspace.c_str(),
              std::string(io::chroma_subsampling_name(info.subsampling)).c_str(), mapping->size());
}

}  // namespace

void add_io_command(CLI::App* app) {
  auto* io = app->add_subcommand("io", "Inspect data and weight files.");
  io->require_subcommand(1);
  auto options = std::make_shared<InspectOptions>();
  auto* inspect = io->add_subcommand(
      "inspect",
      "Print what FILE holds: Parquet (schema, row groups, encodings, codecs, key-value metadata),\n"
      "safetensors (tensors, dtypes, shapes, offsets, metadata; also *.index.json or a checkpoint\n"
      "directory), npy (header), mp4/mkv (streams, codec, frame count, timestamps) or JPEG.\n"
      "See docs/io_media.md.");
  inspect->add_option("file", options->path, "File (or checkpoint directory) to inspect")
      ->required()
      ->check(CLI::ExistingPath);
  inspect->add_option("--rows", options->rows, "Also print the first N rows (values) of each column / tensor")
      ->check(CLI::NonNegativeNumber);
  inspect->add_option("--columns", options->columns, "Only these columns / tensors (comma-separated)")
      ->delimiter(',');
  inspect->add_flag("--json", options->json, "Machine-readable JSON output (values included with --rows)");
  inspect->callback([options] {
    switch (detect_kind(options->path)) {
      case FileKind::kParquet: return inspect_parquet(*options);
      case FileKind::kSafetensors: return inspect_safetensors(*options);
      case FileKind::kCheckpoint: return inspect_checkpoint(*options);
      case FileKind::kNpy: return inspect_npy(*options);
      case FileKind::kVideo: return inspect_video(*options);
      case FileKind::kJpeg: return inspect_jpeg(*options);
    }
  });
}

}  // namespace fluxvla::app
