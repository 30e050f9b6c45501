#include "fluxvla/io/parquet/writer.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <unordered_map>

#include "fluxvla/core/error.h"
#include "fluxvla/core/version.h"
#include "fluxvla/io/atomic_file_writer.h"
#include "fluxvla/io/parquet/compression.h"
#include "fluxvla/io/parquet/encoding.h"
#include "fluxvla/io/parquet/reader.h"

namespace fluxvla::io::parquet {
namespace {

constexpr char kMagic[4] = {'P', 'A', 'R', '1'};

struct PhysicalInfo {
  PhysicalType type;
  int32_t type_length = 0;
  std::optional<ConvertedType> converted;
  LogicalType logical;
  size_t width = 0;  // bytes per PLAIN value (0 for BOOLEAN / BYTE_ARRAY)
};

PhysicalInfo physical_for(DType dtype, const std::string& column) {
  PhysicalInfo p;
  auto integer = [&](int bits, bool is_signed, ConvertedType converted) {
    p.type = PhysicalType::kInt32;
    p.width = 4;
    p.converted = converted;
    p.logical.kind = LogicalType::Kind::kInteger;
    p.logical.int_bit_width = static_cast<int8_t>(bits);
    p.logical.int_signed = is_signed;
  };
  switch (dtype) {
    case DType::kBool: p.type = PhysicalType::kBoolean; break;
    case DType::kUInt8: integer(8, false, ConvertedType::kUint8); break;
    case DType::kInt8: integer(8, true, ConvertedType::kInt8); break;
    case DType::kInt16: integer(16, true, ConvertedType::kInt16); break;
    case DType::kInt32: p.type = PhysicalType::kInt32, p.width = 4; break;
    case DType::kInt64: p.type = PhysicalType::kInt64, p.width = 8; break;
    case DType::kFloat16:
      p.type = PhysicalType::kFixedLenByteArray;
      p.type_length = 2;
      p.width = 2;
      p.logical.kind = LogicalType::Kind::kFloat16;
      break;
    case DType::kFloat32: p.type = PhysicalType::kFloat, p.width = 4; break;
    case DType::kFloat64: p.type = PhysicalType::kDouble, p.width = 8; break;
    case DType::kBFloat16:
      throw InvalidArgument(
          fmt::format("parquet column '{}': bfloat16 has no Parquet type; convert to float32", column));
  }
  return p;
}

// Everything one leaf column chunk needs to be encoded.
struct LeafData {
  PhysicalInfo physical;
  int16_t max_def = 0;
  int16_t max_rep = 0;
  std::vector<int16_t> def, rep;  // empty when the max level is 0
  std::vector<uint8_t> fixed;     // dense PLAIN-width values (BOOLEAN: one byte per value)
  ByteArrays bytes;               // dense BYTE_ARRAY values
  size_t num_levels = 0;
  size_t num_values = 0;
  bool is_bytes = false;
};

void append_physical(const Array& values, int64_t first, int64_t count, const PhysicalInfo& p,
                     LeafData* out) {
  const size_t in_w = dtype_size(values.dtype());
  const uint8_t* src = static_cast<const uint8_t*>(values.raw()) + first * in_w;
  if (p.type == PhysicalType::kBoolean || in_w == p.width) {
    out->fixed.insert(out->fixed.end(), src, src + count * in_w);
    return;
  }
  // Narrow integers widen to INT32.
  for (int64_t i = 0; i < count; ++i) {
    int32_t v = 0;
    switch (values.dtype()) {
      case DType::kUInt8: v = src[i]; break;
      case DType::kInt8: v = reinterpret_cast<const int8_t*>(src)[i]; break;
      case DType::kInt16: v = reinterpret_cast<const int16_t*>(src)[i]; break;
      default: break;
    }
    const uint8_t* b = reinterpret_cast<const uint8_t*>(&v);
    out->fixed.insert(out->fixed.end(), b, b + 4);
  }
}

bool row_valid(const ColumnInput& in, int64_t row) { return !in.validity || in.validity->span<bool>()[row]; }

void check_validity(const ColumnSpec& spec, const ColumnInput& in, int64_t rows) {
  if (!in.validity) return;
  if (in.validity->dtype() != DType::kBool || in.validity->numel() != rows) {
    throw InvalidArgument(fmt::format("parquet column '{}': validity must be bool [{}], got {}", spec.name,
                                      rows, in.validity->describe()));
  }
  if (!spec.nullable) {
    for (bool v : in.validity->span<bool>()) {
      if (!v)
        throw InvalidArgument(
            fmt::format("parquet column '{}' is not nullable but has null rows", spec.name));
    }
  }
}

int64_t rows_of(const ColumnSpec& spec, const ColumnInput& in) {
  switch (spec.kind) {
    case ColumnSpec::Kind::kScalar: return in.values.ndim() == 0 ? 1 : in.values.dim(0);
    case ColumnSpec::Kind::kList:
      return in.offsets ? in.offsets->numel() - 1 : (in.values.ndim() ? in.values.dim(0) : 0);
    case ColumnSpec::Kind::kStringList: return in.offsets ? in.offsets->numel() - 1 : 0;
    default: return static_cast<int64_t>(in.strings.size());
  }
}

// A fixed-shape nested list column (spec.list_shape = [s1, ..., sd], d >= 2): one leaf whose
// levels follow the 3-level LIST nesting. Each list level adds a repeated field (+1 definition)
// and, when nullable, an optional element (+1), so max_def = n + d (1 + n) with n = nullable.
// A value starts a new list at the outermost level whose index changed (its repetition level).
LeafData nested_list_leaf(const ColumnSpec& spec, const ColumnInput& in, int64_t rows) {
  const auto& dims = spec.list_shape;
  const int64_t d = static_cast<int64_t>(dims.size());
  Shape want{rows};
  want.insert(want.end(), dims.begin(), dims.end());
  if (in.offsets || in.values.shape() != want) {
    throw InvalidArgument(fmt::format("parquet nested list column '{}': expected {}{} (no offsets), got {}",
                                      spec.name, dtype_name(spec.dtype), shape_to_string(want),
                                      in.values.describe()));
  }
  int64_t per_row = 1;
  for (const int64_t s : dims) {
    if (s <= 0)
      throw InvalidArgument(
          fmt::format("parquet nested list column '{}': dimensions must be > 0", spec.name));
    per_row *= s;
  }
  std::vector<int64_t> stride(d, 1);  // elements per index step at each level
  for (int64_t l = d - 2; l >= 0; --l) stride[l] = stride[l + 1] * dims[l + 1];
  const int16_t n = spec.nullable ? 1 : 0;
  LeafData leaf;
  leaf.physical = physical_for(spec.dtype, spec.name);
  leaf.max_def = static_cast<int16_t>(n + d * (1 + n));
  leaf.max_rep = static_cast<int16_t>(d);
  const Array flat = in.values.reshape({-1});
  for (int64_t r = 0; r < rows; ++r) {
    if (!row_valid(in, r)) {
      leaf.def.push_back(0);
      leaf.rep.push_back(0);
      continue;
    }
    for (int64_t j = 0; j < per_row; ++j) {
      int16_t rep = 0;
      if (j > 0) {
        for (int64_t l = 0; l < d; ++l) {
          if (j % stride[l] == 0) {
            rep = static_cast<int16_t>(l + 1);
            break;
          }
        }
      }
      leaf.def.push_back(leaf.max_def);
      leaf.rep.push_back(rep);
    }
    append_physical(flat, r * per_row, per_row, leaf.physical, &leaf);
    leaf.num_values += static_cast<size_t>(per_row);
  }
  leaf.num_levels = leaf.def.size();
  return leaf;
}

// Builds the leaf data of one column (two leaves for images).
std::vector<LeafData> leaves_for(const ColumnSpec& spec, const ColumnInput& in, int64_t rows) {
  check_validity(spec, in, rows);
  const int16_t nullable = spec.nullable ? 1 : 0;
  std::vector<LeafData> out;
  switch (spec.kind) {
    case ColumnSpec::Kind::kScalar: {
      if (in.values.dtype() != spec.dtype || in.values.ndim() != 1) {
        throw InvalidArgument(fmt::format("parquet column '{}': expected {}[{}], got {}", spec.name,
                                          dtype_name(spec.dtype), rows, in.values.describe()));
      }
      LeafData leaf;
      leaf.physical = physical_for(spec.dtype, spec.name);
      leaf.max_def = nullable;
      if (!in.validity) {
        append_physical(in.values, 0, rows, leaf.physical, &leaf);
        leaf.num_values = rows;
      } else {
        for (int64_t r = 0; r < rows; ++r) {
          if (row_valid(in, r)) {
            append_physical(in.values, r, 1, leaf.physical, &leaf);
            ++leaf.num_values;
          }
        }
      }
      if (nullable) {
        leaf.def.resize(rows);
        for (int64_t r = 0; r < rows; ++r) leaf.def[r] = row_valid(in, r) ? 1 : 0;
      }
      leaf.num_levels = rows;
      out.push_back(std::move(leaf));
      return out;
    }
    case ColumnSpec::Kind::kString:
    case ColumnSpec::Kind::kBinary: {
      LeafData leaf;
      leaf.physical.type = PhysicalType::kByteArray;
      if (spec.kind == ColumnSpec::Kind::kString) {
        leaf.physical.converted = ConvertedType::kUtf8;
        leaf.physical.logical.kind = LogicalType::Kind::kString;
      }
      leaf.is_bytes = true;
      leaf.max_def = nullable;
      for (int64_t r = 0; r < rows; ++r) {
        const bool valid = row_valid(in, r);
        if (nullable) leaf.def.push_back(valid ? 1 : 0);
        if (valid) {
          leaf.bytes.append(in.strings[r].data(), in.strings[r].size());
          ++leaf.num_values;
        }
      }
      leaf.num_levels = rows;
      out.push_back(std::move(leaf));
      return out;
    }
    case ColumnSpec::Kind::kImage: {
      if (in.paths.size() != in.strings.size()) {
        throw InvalidArgument(fmt::format("parquet image column '{}': {} byte strings but {} paths",
                                          spec.name, in.strings.size(), in.paths.size()));
      }
      for (int field = 0; field < 2; ++field) {
        LeafData leaf;
        leaf.physical.type = PhysicalType::kByteArray;
        if (field == 1) {
          leaf.physical.converted = ConvertedType::kUtf8;
          leaf.physical.logical.kind = LogicalType::Kind::kString;
        }
        leaf.is_bytes = true;
        leaf.max_def = static_cast<int16_t>(nullable + 1);  // optional struct field inside
        const auto& source = field == 0 ? in.strings : in.paths;
        for (int64_t r = 0; r < rows; ++r) {
          const bool valid = row_valid(in, r);
          leaf.def.push_back(valid ? leaf.max_def : 0);
          if (valid) {
            leaf.bytes.append(source[r].data(), source[r].size());
            ++leaf.num_values;
          }
        }
        leaf.num_levels = rows;
        out.push_back(std::move(leaf));
      }
      return out;
    }
    case ColumnSpec::Kind::kStringList: {
      if (!in.offsets || in.offsets->dtype() != DType::kInt64 || in.offsets->numel() != rows + 1) {
        throw InvalidArgument(
            fmt::format("parquet string-list column '{}': offsets must be int64 [rows + 1]", spec.name));
      }
      const auto offsets = in.offsets->span<int64_t>();
      if (offsets[0] != 0 || offsets[rows] != static_cast<int64_t>(in.strings.size())) {
        throw InvalidArgument(fmt::format("parquet string-list column '{}': offsets must run from 0 to {}",
                                          spec.name, in.strings.size()));
      }
      LeafData leaf;
      leaf.physical.type = PhysicalType::kByteArray;
      leaf.physical.converted = ConvertedType::kUtf8;
      leaf.physical.logical.kind = LogicalType::Kind::kString;
      leaf.is_bytes = true;
      const int16_t present = nullable;
      leaf.max_def = static_cast<int16_t>(present + 1 + nullable);
      leaf.max_rep = 1;
      for (int64_t r = 0; r < rows; ++r) {
        if (offsets[r + 1] < offsets[r]) {
          throw InvalidArgument(
              fmt::format("parquet string-list column '{}': offsets decrease at row {}", spec.name, r));
        }
        if (!row_valid(in, r)) {
          leaf.def.push_back(0);
          leaf.rep.push_back(0);
          continue;
        }
        if (offsets[r + 1] == offsets[r]) {
          leaf.def.push_back(present);
          leaf.rep.push_back(0);
          continue;
        }
        for (int64_t j = offsets[r]; j < offsets[r + 1]; ++j) {
          leaf.def.push_back(leaf.max_def);
          leaf.rep.push_back(j == offsets[r] ? 0 : 1);
          leaf.bytes.append(in.strings[j].data(), in.strings[j].size());
          ++leaf.num_values;
        }
      }
      leaf.num_levels = leaf.def.size();
      out.push_back(std::move(leaf));
      return out;
    }
    case ColumnSpec::Kind::kList: {
      if (in.values.dtype() != spec.dtype) {
        throw InvalidArgument(fmt::format("parquet list column '{}': expected {} elements, got {}", spec.name,
                                          dtype_name(spec.dtype), in.values.describe()));
      }
      if (spec.list_shape.size() >= 2) {
        out.push_back(nested_list_leaf(spec, in, rows));
        return out;
      }
      std::vector<int64_t> offsets;
      if (in.offsets) {
        if (in.offsets->dtype() != DType::kInt64 || in.offsets->ndim() != 1) {
          throw InvalidArgument(
              fmt::format("parquet list column '{}': offsets must be int64 [rows + 1]", spec.name));
        }
        const auto o = in.offsets->span<int64_t>();
        offsets.assign(o.begin(), o.end());
        if (offsets.empty() || offsets.front() != 0 || offsets.back() != in.values.numel()) {
          throw InvalidArgument(fmt::format("parquet list column '{}': offsets must start at 0 and end at {}",
                                            spec.name, in.values.numel()));
        }
        for (size_t i = 1; i < offsets.size(); ++i) {
          if (offsets[i] < offsets[i - 1]) {
            throw InvalidArgument(
                fmt::format("parquet list column '{}': offsets decrease at row {}", spec.name, i - 1));
          }
          if (spec.list_length >= 0 && offsets[i] - offsets[i - 1] != spec.list_length &&
              row_valid(in, i - 1)) {
            throw InvalidArgument(
                fmt::format("parquet list column '{}': row {} has {} elements, the spec says {}", spec.name,
                            i - 1, offsets[i] - offsets[i - 1], spec.list_length));
          }
        }
      } else {
        if (in.values.ndim() != 2 || (spec.list_length >= 0 && in.values.dim(1) != spec.list_length)) {
          throw InvalidArgument(fmt::format(
              "parquet list column '{}': expected {}[{}, {}] (or values + offsets), got {}", spec.name,
              dtype_name(spec.dtype), rows, spec.list_length >= 0 ? std::to_string(spec.list_length) : "k",
              in.values.describe()));
        }
        const int64_t k = in.values.dim(1);
        for (int64_t r = 0; r <= rows; ++r) offsets.push_back(r * k);
      }
      LeafData leaf;
      leaf.physical = physical_for(spec.dtype, spec.name);
      const int16_t present = nullable;                           // the list itself is non-null
      const int16_t element = static_cast<int16_t>(present + 1);  // the list has an element
      leaf.max_def = static_cast<int16_t>(element + nullable);    // the element is non-null
      leaf.max_rep = 1;
      const Array flat = in.values.ndim() == 1 ? in.values : in.values.reshape({-1});
      for (int64_t r = 0; r < rows; ++r) {
        if (!row_valid(in, r)) {
          leaf.def.push_back(0);
          leaf.rep.push_back(0);
          continue;
        }
        const int64_t n = offsets[r + 1] - offsets[r];
        if (n == 0) {
          leaf.def.push_back(present);
          leaf.rep.push_back(0);
          continue;
        }
        for (int64_t j = 0; j < n; ++j) {
          leaf.def.push_back(leaf.max_def);
          leaf.rep.push_back(j == 0 ? 0 : 1);
        }
        append_physical(flat, offsets[r], n, leaf.physical, &leaf);
        leaf.num_values += n;
      }
      leaf.num_levels = leaf.def.size();
      out.push_back(std::move(leaf));
      return out;
    }
  }
  return out;
}

// Dense value i as bytes (for dictionary keys and statistics).
std::string_view value_bytes(const LeafData& leaf, size_t i) {
  if (leaf.is_bytes) return leaf.bytes.at(i);
  const size_t w = leaf.physical.type == PhysicalType::kBoolean ? 1 : leaf.physical.width;
  return std::string_view(reinterpret_cast<const char*>(leaf.fixed.data()) + i * w, w);
}

void plain_encode(const LeafData& leaf, size_t first, size_t count, std::string* out) {
  if (leaf.physical.type == PhysicalType::kBoolean) {
    std::vector<uint8_t> packed((count + 7) / 8, 0);
    for (size_t i = 0; i < count; ++i) {
      if (leaf.fixed[first + i]) packed[i / 8] |= static_cast<uint8_t>(1u << (i % 8));
    }
    out->append(reinterpret_cast<const char*>(packed.data()), packed.size());
  } else if (leaf.is_bytes) {
    for (size_t i = first; i < first + count; ++i) {
      const std::string_view v = leaf.bytes.at(i);
      const uint32_t n = static_cast<uint32_t>(v.size());
      out->append(reinterpret_cast<const char*>(&n), 4);
      out->append(v.data(), v.size());
    }
  } else {
    const size_t w = leaf.physical.width;
    out->append(reinterpret_cast<const char*>(leaf.fixed.data()) + first * w, count * w);
  }
}

void append_levels(const std::vector<int16_t>& levels, size_t first, size_t count, int16_t max_level,
                   std::string* out) {
  std::vector<uint32_t> values(levels.begin() + first, levels.begin() + first + count);
  std::string encoded;
  rle_encode(values.data(), values.size(), bit_width_for(static_cast<uint64_t>(max_level)), &encoded);
  const uint32_t n = static_cast<uint32_t>(encoded.size());
  out->append(reinterpret_cast<const char*>(&n), 4);
  out->append(encoded);
}

// Total order used for min/max statistics (the Parquet TYPE_ORDER for each physical type).
bool less_than(const LeafData& leaf, std::string_view a, std::string_view b) {
  auto load = [](std::string_view s, auto tag) {
    decltype(tag) v;
    std::memcpy(&v, s.data(), sizeof(v));
    return v;
  };
  switch (leaf.physical.type) {
    case PhysicalType::kBoolean: return a[0] < b[0];
    case PhysicalType::kInt32:
      if (leaf.physical.logical.kind == LogicalType::Kind::kInteger && !leaf.physical.logical.int_signed) {
        return load(a, uint32_t{}) < load(b, uint32_t{});
      }
      return load(a, int32_t{}) < load(b, int32_t{});
    case PhysicalType::kInt64: return load(a, int64_t{}) < load(b, int64_t{});
    case PhysicalType::kFloat: return load(a, float{}) < load(b, float{});
    case PhysicalType::kDouble: return load(a, double{}) < load(b, double{});
    case PhysicalType::kFixedLenByteArray:
      if (leaf.physical.logical.kind == LogicalType::Kind::kFloat16) {
        return Float16{load(a, uint16_t{})}.to_float() < Float16{load(b, uint16_t{})}.to_float();
      }
      [[fallthrough]];
    default:
      return std::lexicographical_compare(a.begin(), a.end(), b.begin(), b.end(), [](char x, char y) {
        return static_cast<unsigned char>(x) < static_cast<unsigned char>(y);
      });
  }
}

bool is_nan(const LeafData& leaf, std::string_view v) {
  if (leaf.physical.type == PhysicalType::kFloat) {
    float f;
    std::memcpy(&f, v.data(), 4);
    return std::isnan(f);
  }
  if (leaf.physical.type == PhysicalType::kDouble) {
    double d;
    std::memcpy(&d, v.data(), 8);
    return std::isnan(d);
  }
  if (leaf.physical.logical.kind == LogicalType::Kind::kFloat16) {
    uint16_t h;
    std::memcpy(&h, v.data(), 2);
    return std::isnan(Float16{h}.to_float());
  }
  return false;
}

// Writes -0.0 for a zero minimum and +0.0 for a zero maximum, as the format asks.
std::string normalize_zero(const LeafData& leaf, std::string v, bool is_min) {
  if (leaf.physical.type == PhysicalType::kFloat) {
    float f;
    std::memcpy(&f, v.data(), 4);
    if (f == 0.0f) f = is_min ? -0.0f : 0.0f;
    std::memcpy(v.data(), &f, 4);
  } else if (leaf.physical.type == PhysicalType::kDouble) {
    double d;
    std::memcpy(&d, v.data(), 8);
    if (d == 0.0) d = is_min ? -0.0 : 0.0;
    std::memcpy(v.data(), &d, 8);
  }
  return v;
}

std::optional<Statistics> compute_statistics(const LeafData& leaf) {
  Statistics s;
  s.null_count = static_cast<int64_t>(leaf.num_levels - leaf.num_values);
  std::optional<std::string_view> lo, hi;
  for (size_t i = 0; i < leaf.num_values; ++i) {
    const std::string_view v = value_bytes(leaf, i);
    if (is_nan(leaf, v)) continue;
    if (!lo || less_than(leaf, v, *lo)) lo = v;
    if (!hi || less_than(leaf, *hi, v)) hi = v;
  }
  if (lo) {
    s.min_value = normalize_zero(leaf, std::string(*lo), true);
    s.max_value = normalize_zero(leaf, std::string(*hi), false);
  }
  return s;
}

struct DictionaryEncoding {
  std::vector<uint32_t> indices;  // per dense value
  std::vector<size_t> entries;    // dense index of each dictionary entry's first occurrence
};

// Builds a dictionary when it pays: smaller than PLAIN by 20% and under the page limit.
std::optional<DictionaryEncoding> try_dictionary(const LeafData& leaf, const WriterOptions& options) {
  if (!options.dictionary || leaf.physical.type == PhysicalType::kBoolean || leaf.num_values == 0)
    return std::nullopt;
  DictionaryEncoding d;
  d.indices.reserve(leaf.num_values);
  std::unordered_map<std::string_view, uint32_t> index;
  size_t dictionary_bytes = 0, plain_bytes = 0;
  for (size_t i = 0; i < leaf.num_values; ++i) {
    const std::string_view v = value_bytes(leaf, i);
    plain_bytes += v.size() + (leaf.is_bytes ? 4 : 0);
    auto [it, inserted] = index.emplace(v, static_cast<uint32_t>(d.entries.size()));
    if (inserted) {
      d.entries.push_back(i);
      dictionary_bytes += v.size() + (leaf.is_bytes ? 4 : 0);
      if (dictionary_bytes > options.dictionary_page_limit) return std::nullopt;
    }
    d.indices.push_back(it->second);
  }
  const size_t index_bytes = leaf.num_values * bit_width_for(d.entries.size() - 1) / 8 + 1;
  if (dictionary_bytes + index_bytes > plain_bytes * 8 / 10) return std::nullopt;
  return d;
}

}  // namespace

ParquetWriter::ParquetWriter(const std::string& path, std::vector<ColumnSpec> columns, WriterOptions options)
    : path_(path), specs_(std::move(columns)), options_(std::move(options)) {
  if (specs_.empty()) throw InvalidArgument(fmt::format("parquet writer for '{}': no columns", path));
  std::set<std::string> names;
  SchemaElement root;
  root.name = "schema";
  root.num_children = static_cast<int32_t>(specs_.size());
  metadata_.schema.push_back(root);
  for (const ColumnSpec& spec : specs_) {
    if (spec.name.empty() || !names.insert(spec.name).second) {
      throw InvalidArgument(
          fmt::format("parquet writer for '{}': column name '{}' is empty or repeated", path, spec.name));
    }
    const Repetition repetition = spec.nullable ? Repetition::kOptional : Repetition::kRequired;
    auto leaf_element = [&](const std::string& name, DType dtype, Repetition rep) {
      const PhysicalInfo p = physical_for(dtype, spec.name);
      SchemaElement e;
      e.name = name;
      e.type = p.type;
      e.type_length = p.type_length;
      e.repetition = rep;
      e.converted_type = p.converted;
      e.logical_type = p.logical;
      return e;
    };
    auto bytes_element = [&](const std::string& name, bool is_string) {
      SchemaElement e;
      e.name = name;
      e.type = PhysicalType::kByteArray;
      e.repetition = repetition;
      if (is_string) {
        e.converted_type = ConvertedType::kUtf8;
        e.logical_type.kind = LogicalType::Kind::kString;
      }
      return e;
    };
    switch (spec.kind) {
      case ColumnSpec::Kind::kScalar:
        metadata_.schema.push_back(leaf_element(spec.name, spec.dtype, repetition));
        break;
      case ColumnSpec::Kind::kString: metadata_.schema.push_back(bytes_element(spec.name, true)); break;
      case ColumnSpec::Kind::kBinary: metadata_.schema.push_back(bytes_element(spec.name, false)); break;
      case ColumnSpec::Kind::kStringList:
      case ColumnSpec::Kind::kList: {
        SchemaElement group;
        group.name = spec.name;
        group.repetition = repetition;
        group.num_children = 1;
        group.converted_type = ConvertedType::kList;
        group.logical_type.kind = LogicalType::Kind::kList;
        SchemaElement list;
        list.name = "list";
        list.repetition = Repetition::kRepeated;
        list.num_children = 1;
        metadata_.schema.push_back(group);
        metadata_.schema.push_back(list);
        if (spec.kind == ColumnSpec::Kind::kList && spec.list_shape.size() >= 2) {
          for (size_t level = 1; level < spec.list_shape.size(); ++level) {
            SchemaElement inner = group;
            inner.name = "element";
            metadata_.schema.push_back(inner);
            metadata_.schema.push_back(list);
          }
          metadata_.schema.push_back(leaf_element("element", spec.dtype, repetition));
        } else if (spec.kind == ColumnSpec::Kind::kStringList) {
          metadata_.schema.push_back(bytes_element("element", true));
        } else {
          metadata_.schema.push_back(leaf_element("element", spec.dtype, repetition));
        }
        break;
      }
      case ColumnSpec::Kind::kImage: {
        SchemaElement group;
        group.name = spec.name;
        group.repetition = repetition;
        group.num_children = 2;
        metadata_.schema.push_back(group);
        metadata_.schema.push_back(bytes_element("bytes", false));
        metadata_.schema.push_back(bytes_element("path", true));
        break;
      }
    }
  }
  metadata_.version = 2;
  metadata_.created_by =
      options_.created_by.empty() ? fmt::format("fluxvla version {}", engine_version()) : options_.created_by;
  metadata_.key_value_metadata = options_.key_value_metadata;
  metadata_.has_column_orders = true;
  file_ = std::make_unique<AtomicFileWriter>(path);
  write(std::string(kMagic, 4));
}

ParquetWriter::~ParquetWriter() = default;  // an unclosed AtomicFileWriter removes its temporary

void ParquetWriter::write(const std::string& bytes) {
  file_->write(bytes);
  offset_ += static_cast<int64_t>(bytes.size());
}

void ParquetWriter::write_row_group(const std::vector<ColumnInput>& columns) {
  if (closed_) throw InvalidArgument(fmt::format("parquet writer for '{}': already closed", path_));
  if (failed_) throw InvalidArgument(fmt::format("parquet writer for '{}': an earlier write failed", path_));
  if (columns.size() != specs_.size()) {
    throw InvalidArgument(fmt::format("parquet writer for '{}': {} columns given, the schema has {}", path_,
                                      columns.size(), specs_.size()));
  }
  failed_ = true;  // cleared on success
  const int64_t rows = rows_of(specs_[0], columns[0]);
  std::vector<std::vector<LeafData>> all;
  for (size_t c = 0; c < specs_.size(); ++c) {
    const int64_t n = rows_of(specs_[c], columns[c]);
    if (n != rows) {
      throw InvalidArgument(
          fmt::format("parquet writer for '{}': column '{}' has {} rows, column '{}' has {}", path_,
                      specs_[c].name, n, specs_[0].name, rows));
    }
    all.push_back(leaves_for(specs_[c], columns[c], rows));
  }
  RowGroup group;
  group.num_rows = rows;
  int64_t group_compressed = 0;
  std::vector<std::vector<std::string>> paths;
  for (size_t c = 0; c < specs_.size(); ++c) {
    const ColumnSpec& spec = specs_[c];
    std::vector<std::vector<std::string>> leaf_paths;
    if (spec.kind == ColumnSpec::Kind::kList || spec.kind == ColumnSpec::Kind::kStringList) {
      std::vector<std::string> path{spec.name};
      const size_t levels = std::max<size_t>(1, spec.list_shape.size());
      for (size_t level = 0; level < levels; ++level) {
        path.push_back("list");
        path.push_back("element");
      }
      leaf_paths = {path};
    } else if (spec.kind == ColumnSpec::Kind::kImage)
      leaf_paths = {{spec.name, "bytes"}, {spec.name, "path"}};
    else
      leaf_paths = {{spec.name}};
    for (size_t l = 0; l < all[c].size(); ++l) {
      const LeafData& leaf = all[c][l];
      ColumnMetaData meta;
      meta.type = leaf.physical.type;
      meta.path_in_schema = leaf_paths[l];
      meta.codec = options_.codec;
      meta.num_values = static_cast<int64_t>(leaf.num_levels);
      const int64_t chunk_start = offset_;
      int64_t uncompressed_total = 0, compressed_total = 0;
      auto emit_page = [&](PageHeader header, const std::string& body) {
        std::string compressed;
        compress(options_.codec, reinterpret_cast<const uint8_t*>(body.data()), body.size(), &compressed);
        header.uncompressed_page_size = static_cast<int32_t>(body.size());
        header.compressed_page_size = static_cast<int32_t>(compressed.size());
        const std::string h = serialize_page_header(header);
        write(h);
        write(compressed);
        uncompressed_total += static_cast<int64_t>(h.size() + body.size());
        compressed_total += static_cast<int64_t>(h.size() + compressed.size());
      };
      const auto dictionary = try_dictionary(leaf, options_);
      if (dictionary) {
        meta.dictionary_page_offset = offset_;
        std::string body;
        for (size_t e : dictionary->entries) plain_encode(leaf, e, 1, &body);
        PageHeader header;
        header.type = PageType::kDictionaryPage;
        header.dictionary_page =
            DictionaryPageHeader{static_cast<int32_t>(dictionary->entries.size()), Encoding::kPlain, false};
        emit_page(header, body);
      }
      meta.data_page_offset = offset_;
      // Pages split at row boundaries (repetition level 0) near the target page size.
      const size_t value_bytes_total =
          leaf.is_bytes ? leaf.bytes.bytes.size() + 4 * leaf.num_values : leaf.fixed.size();
      const size_t bytes_per_level =
          std::max<size_t>(1, value_bytes_total / std::max<size_t>(1, leaf.num_levels));
      const size_t levels_per_page = std::max<size_t>(1, options_.data_page_size / bytes_per_level);
      size_t level = 0, value = 0;
      do {
        size_t end = std::min(leaf.num_levels, level + levels_per_page);
        while (end < leaf.num_levels && leaf.max_rep > 0 && leaf.rep[end] != 0) ++end;
        size_t values_in_page = end - level;
        if (leaf.max_def > 0) {
          values_in_page = 0;
          for (size_t i = level; i < end; ++i) values_in_page += leaf.def[i] == leaf.max_def;
        }
        std::string body;
        if (leaf.max_rep > 0) append_levels(leaf.rep, level, end - level, leaf.max_rep, &body);
        if (leaf.max_def > 0) append_levels(leaf.def, level, end - level, leaf.max_def, &body);
        PageHeader header;
        header.type = PageType::kDataPage;
        DataPageHeader d;
        d.num_values = static_cast<int32_t>(end - level);
        if (dictionary) {
          d.encoding = Encoding::kRleDictionary;
          // At least 1 bit, as Arrow writes (a 0-bit width trips some readers).
          const int width = std::max(1, bit_width_for(dictionary->entries.size() - 1));
          body.push_back(static_cast<char>(width));
          rle_encode(dictionary->indices.data() + value, values_in_page, width, &body);
        } else {
          d.encoding = Encoding::kPlain;
          plain_encode(leaf, value, values_in_page, &body);
        }
        header.data_page = d;
        emit_page(header, body);
        level = end;
        value += values_in_page;
      } while (level < leaf.num_levels);
      meta.encodings = dictionary
                           ? std::vector<Encoding>{Encoding::kPlain, Encoding::kRle, Encoding::kRleDictionary}
                           : std::vector<Encoding>{Encoding::kPlain, Encoding::kRle};
      meta.total_uncompressed_size = uncompressed_total;
      meta.total_compressed_size = compressed_total;
      if (options_.statistics) meta.statistics = compute_statistics(leaf);
      ColumnChunk chunk;
      chunk.file_offset = chunk_start;
      chunk.meta_data = std::move(meta);
      group.total_byte_size += uncompressed_total;
      group_compressed += compressed_total;
      group.columns.push_back(std::move(chunk));
    }
  }
  group.total_compressed_size = group_compressed;
  metadata_.row_groups.push_back(std::move(group));
  metadata_.num_rows += rows;
  num_rows_ += rows;
  failed_ = false;
}

void ParquetWriter::copy_row_groups(const ParquetReader& source, const std::vector<int>& row_groups) {
  if (closed_) throw InvalidArgument(fmt::format("parquet writer for '{}': already closed", path_));
  if (failed_) throw InvalidArgument(fmt::format("parquet writer for '{}': an earlier write failed", path_));
  const FileMetaData& src = source.metadata();
  auto same = [](const SchemaElement& a, const SchemaElement& b) {
    return a.name == b.name && a.type == b.type && a.type_length == b.type_length &&
           a.repetition.value_or(Repetition::kRequired) == b.repetition.value_or(Repetition::kRequired) &&
           a.num_children == b.num_children && a.converted_type == b.converted_type;
  };
  bool schema_ok = src.schema.size() == metadata_.schema.size();
  for (size_t i = 1; schema_ok && i < src.schema.size(); ++i)
    schema_ok = same(src.schema[i], metadata_.schema[i]);
  if (!schema_ok) {
    throw InvalidArgument(fmt::format(
        "parquet writer for '{}': cannot copy row groups of '{}': its schema differs", path_, source.path()));
  }
  failed_ = true;  // cleared on success
  std::ifstream in(source.path(), std::ios::binary);
  if (!in) throw IoError(fmt::format("{}: cannot open for copying row groups", source.path()));
  std::string buffer;
  for (const int g : row_groups) {
    if (g < 0 || g >= source.num_row_groups()) {
      throw InvalidArgument(fmt::format("parquet writer for '{}': '{}' has no row group {} (it has {})",
                                        path_, source.path(), g, source.num_row_groups()));
    }
    RowGroup group = src.row_groups[g];
    int64_t compressed = 0;
    for (ColumnChunk& chunk : group.columns) {
      ColumnMetaData& meta = *chunk.meta_data;  // the reader rejects chunks without metadata
      // A chunk is its optional dictionary page followed by its data pages, contiguous.
      int64_t start = meta.data_page_offset;
      if (meta.dictionary_page_offset && *meta.dictionary_page_offset > 0)
        start = std::min(start, *meta.dictionary_page_offset);
      const int64_t length = meta.total_compressed_size;
      if (start < 4 || length <= 0 || start + length > source.file_size()) {
        throw FormatError(fmt::format("{}: row group {} column '{}': chunk [{}, +{}) is outside the file",
                                      source.path(), g, fmt::join(meta.path_in_schema, "."), start, length));
      }
      buffer.resize(static_cast<size_t>(length));
      in.seekg(start);
      if (!in.read(buffer.data(), length))
        throw IoError(fmt::format("{}: short read copying row group {}", source.path(), g));
      const int64_t delta = offset_ - start;
      meta.data_page_offset += delta;
      if (meta.dictionary_page_offset && *meta.dictionary_page_offset > 0)
        *meta.dictionary_page_offset += delta;
      chunk.file_offset = chunk.file_offset > 0 ? chunk.file_offset + delta : offset_;
      write(buffer);
      compressed += length;
    }
    group.total_compressed_size = compressed;
    metadata_.num_rows += group.num_rows;
    num_rows_ += group.num_rows;
    metadata_.row_groups.push_back(std::move(group));
  }
  failed_ = false;
}

void ParquetWriter::close() {
  if (closed_) return;
  if (failed_)
    throw InvalidArgument(
        fmt::format("parquet writer for '{}': an earlier write failed; not finalizing", path_));
  const std::string footer = serialize_file_metadata(metadata_);
  write(footer);
  const uint32_t n = static_cast<uint32_t>(footer.size());
  write(std::string(reinterpret_cast<const char*>(&n), 4));
  write(std::string(kMagic, 4));
  file_->commit();
  closed_ = true;
}

std::string ParquetWriter::huggingface_metadata(const std::vector<ColumnSpec>& columns) {
  nlohmann::ordered_json features = nlohmann::ordered_json::object();
  for (const ColumnSpec& c : columns) {
    switch (c.kind) {
      case ColumnSpec::Kind::kScalar:
        features[c.name] = {{"dtype", std::string(dtype_name(c.dtype))}, {"_type", "Value"}};
        break;
      case ColumnSpec::Kind::kString: features[c.name] = {{"dtype", "string"}, {"_type", "Value"}}; break;
      case ColumnSpec::Kind::kBinary: features[c.name] = {{"dtype", "binary"}, {"_type", "Value"}}; break;
      case ColumnSpec::Kind::kImage: features[c.name] = {{"_type", "Image"}}; break;
      case ColumnSpec::Kind::kStringList:
        features[c.name] = {{"feature", {{"dtype", "string"}, {"_type", "Value"}}}, {"_type", "Sequence"}};
        break;
      case ColumnSpec::Kind::kList: {
        if (c.list_shape.size() >= 2) {  // HF datasets' ArrayXD (LeRobot's 2-D..5-D features)
          features[c.name] = {{"shape", c.list_shape},
                              {"dtype", std::string(dtype_name(c.dtype))},
                              {"_type", fmt::format("Array{}D", c.list_shape.size())}};
          break;
        }
        nlohmann::ordered_json f;
        f["feature"] = {{"dtype", std::string(dtype_name(c.dtype))}, {"_type", "Value"}};
        if (c.list_length >= 0) f["length"] = c.list_length;
        f["_type"] = "Sequence";
        features[c.name] = f;
        break;
      }
    }
  }
  nlohmann::ordered_json out;
  out["info"] = {{"features", features}};
  return out.dump();
}

}  // namespace fluxvla::io::parquet
