#include "fluxvla/io/safetensors.h"

#include <algorithm>
#include <cstring>
#include <limits>
#include <set>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "fluxvla/core/error.h"
#include "fluxvla/io/atomic_file_writer.h"

namespace fluxvla::io {
namespace {

constexpr uint64_t kMaxHeaderSize = 100'000'000;  // the reference implementation's limit

struct DTypeName {
  DType dtype;
  std::string_view name;
};
constexpr DTypeName kDTypeNames[] = {
    {DType::kBool, "BOOL"},   {DType::kUInt8, "U8"},    {DType::kInt8, "I8"},     {DType::kInt16, "I16"},
    {DType::kInt32, "I32"},   {DType::kInt64, "I64"},   {DType::kFloat16, "F16"}, {DType::kBFloat16, "BF16"},
    {DType::kFloat32, "F32"}, {DType::kFloat64, "F64"},
};

uint64_t read_u64_le(const uint8_t* p) {
  uint64_t v = 0;
  for (int i = 7; i >= 0; --i) v = (v << 8) | p[i];
  return v;
}

std::string tensor_context(const std::string& what, const std::string& name) {
  return fmt::format("{}: tensor '{}'", what, name);
}

SafetensorsTensorInfo parse_entry(const std::string& what, const std::string& name,
                                  const nlohmann::json& entry, uint64_t data_size) {
  const std::string where = tensor_context(what, name);
  if (!entry.is_object()) throw FormatError(fmt::format("{}: header entry is not an object", where));
  SafetensorsTensorInfo info;
  info.name = name;
  const auto dtype_it = entry.find("dtype");
  if (dtype_it == entry.end() || !dtype_it->is_string()) {
    throw FormatError(fmt::format("{}: missing string field 'dtype'", where));
  }
  const std::string dtype_text = dtype_it->get<std::string>();
  const auto dtype = safetensors_dtype_from_name(dtype_text);
  if (!dtype) {
    throw FormatError(
        fmt::format("{}: unsupported dtype '{}' (supported: F64 F32 F16 BF16 I64 I32 I16 I8 U8 BOOL)", where,
                    dtype_text));
  }
  info.dtype = *dtype;
  const auto shape_it = entry.find("shape");
  if (shape_it == entry.end() || !shape_it->is_array()) {
    throw FormatError(fmt::format("{}: missing array field 'shape'", where));
  }
  for (const auto& extent : *shape_it) {
    if (!extent.is_number_unsigned() ||
        extent.get<uint64_t>() > static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) {
      throw FormatError(fmt::format("{}: shape {} has an entry that is not a non-negative integer", where,
                                    shape_it->dump()));
    }
    info.shape.push_back(static_cast<int64_t>(extent.get<uint64_t>()));
  }
  const auto offsets_it = entry.find("data_offsets");
  if (offsets_it == entry.end() || !offsets_it->is_array() || offsets_it->size() != 2 ||
      !(*offsets_it)[0].is_number_unsigned() || !(*offsets_it)[1].is_number_unsigned()) {
    throw FormatError(
        fmt::format("{}: 'data_offsets' must be two non-negative integers [begin, end]", where));
  }
  info.begin = (*offsets_it)[0].get<uint64_t>();
  info.end = (*offsets_it)[1].get<uint64_t>();
  if (info.begin > info.end) {
    throw FormatError(fmt::format("{}: data_offsets [{}, {}] have begin > end", where, info.begin, info.end));
  }
  // numel * element size, with overflow checks.
  uint64_t numel = 1;
  for (const int64_t extent : info.shape) {
    const auto e = static_cast<uint64_t>(extent);
    if (e != 0 && numel > std::numeric_limits<uint64_t>::max() / e) {
      throw FormatError(fmt::format("{}: shape {} overflows", where, shape_to_string(info.shape)));
    }
    numel *= e;
  }
  const uint64_t elem = dtype_size(info.dtype);
  if (numel > std::numeric_limits<uint64_t>::max() / elem ||
      numel > static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) {
    throw FormatError(fmt::format("{}: shape {} overflows", where, shape_to_string(info.shape)));
  }
  if (numel * elem != info.nbytes()) {
    throw FormatError(fmt::format("{}: {} shape {} needs {} bytes but data_offsets [{}, {}] hold {}", where,
                                  dtype_text, shape_to_string(info.shape), numel * elem, info.begin, info.end,
                                  info.nbytes()));
  }
  if (info.end > data_size) {
    throw FormatError(fmt::format("{}: data_offsets [{}, {}] run past the data section ({} bytes)", where,
                                  info.begin, info.end, data_size));
  }
  return info;
}

// Layout order of the reference writer: larger elements first, then name.
std::vector<size_t> layout_order(const NamedArrays& tensors) {
  std::set<std::string_view> names;
  for (const auto& [name, array] : tensors) {
    if (name.empty()) throw InvalidArgument("safetensors: empty tensor name");
    if (name == "__metadata__") throw InvalidArgument("safetensors: '__metadata__' cannot be a tensor name");
    if (!names.insert(name).second)
      throw InvalidArgument(fmt::format("safetensors: duplicate tensor '{}'", name));
  }
  std::vector<size_t> order(tensors.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    const size_t sa = dtype_size(tensors[a].second.dtype());
    const size_t sb = dtype_size(tensors[b].second.dtype());
    if (sa != sb) return sa > sb;
    return tensors[a].first < tensors[b].first;
  });
  return order;
}

std::string build_header(const NamedArrays& tensors, const std::vector<size_t>& order,
                         const std::map<std::string, std::string>& metadata) {
  nlohmann::ordered_json header = nlohmann::ordered_json::object();
  if (!metadata.empty()) {
    nlohmann::ordered_json meta = nlohmann::ordered_json::object();
    for (const auto& [k, v] : metadata) meta[k] = v;
    header["__metadata__"] = std::move(meta);
  }
  uint64_t offset = 0;
  for (const size_t i : order) {
    const auto& [name, array] = tensors[i];
    nlohmann::ordered_json entry;
    entry["dtype"] = std::string(safetensors_dtype_name(array.dtype()));
    entry["shape"] = array.shape();
    const uint64_t end = offset + array.nbytes();
    entry["data_offsets"] = {offset, end};
    header[name] = std::move(entry);
    offset = end;
  }
  std::string text = header.dump();
  // Pad so that 8 + N is a multiple of 8 (keeps every tensor aligned to its element size).
  while (text.size() % 8 != 0) text.push_back(' ');
  return text;
}

std::string length_prefix(uint64_t n) {
  std::string out(8, '\0');
  for (int i = 0; i < 8; ++i) out[i] = static_cast<char>((n >> (8 * i)) & 0xff);
  return out;
}

}  // namespace

std::string_view safetensors_dtype_name(DType dtype) {
  for (const auto& entry : kDTypeNames) {
    if (entry.dtype == dtype) return entry.name;
  }
  throw InvalidArgument("safetensors: unknown dtype");
}

std::optional<DType> safetensors_dtype_from_name(std::string_view name) {
  for (const auto& entry : kDTypeNames) {
    if (entry.name == name) return entry.dtype;
  }
  return std::nullopt;
}

SafetensorsHeader parse_safetensors_header(std::string_view json_text, uint64_t data_size,
                                           const std::string& what) {
  nlohmann::json header;
  std::set<std::string> seen;
  std::string duplicate;
  const auto detect_duplicates = [&](int depth, nlohmann::json::parse_event_t event, nlohmann::json& parsed) {
    if (event == nlohmann::json::parse_event_t::key && depth == 1 && parsed.is_string()) {
      if (!seen.insert(parsed.get<std::string>()).second && duplicate.empty())
        duplicate = parsed.get<std::string>();
    }
    return true;
  };
  try {
    header = nlohmann::json::parse(json_text.begin(), json_text.end(), detect_duplicates);
  } catch (const nlohmann::json::exception& e) {
    throw FormatError(fmt::format("{}: header is not valid JSON: {}", what, e.what()));
  }
  if (!header.is_object()) throw FormatError(fmt::format("{}: header is not a JSON object", what));
  if (!duplicate.empty()) throw FormatError(fmt::format("{}: header names '{}' twice", what, duplicate));

  SafetensorsHeader out;
  for (const auto& [key, value] : header.items()) {
    if (key == "__metadata__") {
      if (!value.is_object()) throw FormatError(fmt::format("{}: __metadata__ is not an object", what));
      for (const auto& [mk, mv] : value.items()) {
        if (!mv.is_string()) {
          throw FormatError(fmt::format("{}: __metadata__ value of '{}' is not a string", what, mk));
        }
        out.metadata[mk] = mv.get<std::string>();
      }
      continue;
    }
    out.tensors.push_back(parse_entry(what, key, value, data_size));
  }
  std::sort(out.tensors.begin(), out.tensors.end(), [](const auto& a, const auto& b) {
    return a.begin != b.begin ? a.begin < b.begin : a.end < b.end;
  });
  uint64_t cursor = 0;
  const SafetensorsTensorInfo* previous = nullptr;
  for (const auto& t : out.tensors) {
    if (t.begin < cursor) {
      throw FormatError(fmt::format("{}: tensor '{}' bytes [{}, {}) overlap tensor '{}' bytes [{}, {})", what,
                                    t.name, t.begin, t.end, previous->name, previous->begin, previous->end));
    }
    if (t.begin > cursor) {
      throw FormatError(fmt::format("{}: tensor '{}' starts at {} leaving a hole after byte {}", what, t.name,
                                    t.begin, cursor));
    }
    cursor = t.end;
    if (t.nbytes() > 0) previous = &t;
  }
  if (cursor != data_size) {
    throw FormatError(
        fmt::format("{}: tensors cover {} bytes but the data section has {}", what, cursor, data_size));
  }
  return out;
}

SafetensorsFile SafetensorsFile::open(const std::filesystem::path& path) {
  SafetensorsFile file;
  file.mapping_ = MappedFile::open(path);
  const std::string what = file.mapping_->path();
  const uint64_t size = file.mapping_->size();
  if (size < 8)
    throw FormatError(fmt::format("{}: {} bytes is too short for a safetensors header", what, size));
  const uint64_t n = read_u64_le(file.mapping_->data());
  if (n == 0) throw FormatError(fmt::format("{}: header length is 0", what));
  if (n > kMaxHeaderSize) {
    throw FormatError(fmt::format("{}: header length {} exceeds the limit of {}", what, n, kMaxHeaderSize));
  }
  if (n > size - 8) {
    throw FormatError(
        fmt::format("{}: header length {} runs past the end of the file ({} bytes)", what, n, size));
  }
  file.header_size_ = n;
  const char* text = reinterpret_cast<const char*>(file.mapping_->data() + 8);
  if (text[0] != '{') throw FormatError(fmt::format("{}: header does not start with '{{'", what));
  SafetensorsHeader header = parse_safetensors_header(std::string_view(text, n), size - 8 - n, what);
  file.tensors_ = std::move(header.tensors);
  file.metadata_ = std::move(header.metadata);
  for (size_t i = 0; i < file.tensors_.size(); ++i) {
    auto& t = file.tensors_[i];
    t.aligned = (file.data_offset() + t.begin) % dtype_size(t.dtype) == 0;
    file.by_name_.emplace(t.name, i);
  }
  return file;
}

bool SafetensorsFile::contains(std::string_view name) const { return by_name_.find(name) != by_name_.end(); }

const SafetensorsTensorInfo& SafetensorsFile::info(std::string_view name) const {
  const auto it = by_name_.find(name);
  if (it == by_name_.end()) {
    throw InvalidArgument(
        fmt::format("{}: no tensor named '{}' ({} tensors)", path(), name, tensors_.size()));
  }
  return tensors_[it->second];
}

Array SafetensorsFile::tensor(std::string_view name) const {
  const SafetensorsTensorInfo& t = info(name);
  const uint8_t* p = mapping_->data() + data_offset() + t.begin;
  if (t.dtype == DType::kBool) {
    for (uint64_t i = 0; i < t.nbytes(); ++i) {
      if (p[i] > 1) {
        throw FormatError(fmt::format("{}: BOOL byte {} is {} (must be 0 or 1)",
                                      tensor_context(path(), t.name), i, static_cast<int>(p[i])));
      }
    }
  }
  if (t.nbytes() == 0) return Array::zeros(t.dtype, t.shape);
  if (!t.aligned) {
    Array out = Array::zeros(t.dtype, t.shape);
    std::memcpy(out.raw_mutable(), p, t.nbytes());
    return out;
  }
  return Array::borrow_readonly(p, t.dtype, t.shape, mapping_);
}

std::map<std::string, Array> SafetensorsFile::load_all() const {
  std::map<std::string, Array> out;
  for (const auto& t : tensors_) out.emplace(t.name, tensor(t.name));
  return out;
}

std::string serialize_safetensors(const NamedArrays& tensors,
                                  const std::map<std::string, std::string>& metadata) {
  const std::vector<size_t> order = layout_order(tensors);
  const std::string header = build_header(tensors, order, metadata);
  std::string out = length_prefix(header.size()) + header;
  for (const size_t i : order) {
    const Array& a = tensors[i].second;
    out.append(static_cast<const char*>(a.raw()), a.nbytes());
  }
  return out;
}

void write_safetensors(const std::filesystem::path& path, const NamedArrays& tensors,
                       const std::map<std::string, std::string>& metadata) {
  const std::vector<size_t> order = layout_order(tensors);
  const std::string header = build_header(tensors, order, metadata);
  AtomicFileWriter out(path);
  out.write(length_prefix(header.size()));
  out.write(header);
  for (const size_t i : order) {
    const Array& a = tensors[i].second;
    out.write(a.raw(), a.nbytes());
  }
  out.commit();
}

}  // namespace fluxvla::io
