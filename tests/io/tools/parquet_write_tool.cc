// Test tool: writes a Parquet file with fluxvla's ParquetWriter from a JSON description, so the
// Python reference tests can check what pyarrow reads back.
//
// usage: parquet_write_tool SPEC.json
// {"path": "out.parquet", "codec": "SNAPPY", "dictionary": true, "page_size": 1048576,
//  "huggingface": true,
//  "columns": [{"name": "x", "kind": "scalar|string|binary|list|image", "dtype": "float32",
//               "list_length": -1, "nullable": true}],
//  "row_groups": [{"x": [1.5, null, ...], ...}, ...]}
// Binary values are hex strings; images are {"bytes": hex, "path": str}; lists and
// string_list values are arrays. Kinds: scalar, string, binary, list, string_list, image.
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>

#include "fluxvla/core/error.h"
#include "fluxvla/io/parquet/writer.h"

using namespace fluxvla;
using namespace fluxvla::io::parquet;
using nlohmann::json;

namespace {

std::string unhex(const std::string& h) {
  std::string out;
  for (size_t i = 0; i + 1 < h.size(); i += 2)
    out.push_back(static_cast<char>(std::stoi(h.substr(i, 2), nullptr, 16)));
  return out;
}

void put(Array* a, int64_t i, const json& v) {
  const double x = v.is_null() ? 0.0 : (v.is_boolean() ? (v.get<bool>() ? 1.0 : 0.0) : v.get<double>());
  switch (a->dtype()) {
    case DType::kBool: a->mutable_span<bool>()[i] = x != 0; break;
    case DType::kUInt8: a->mutable_span<uint8_t>()[i] = static_cast<uint8_t>(x); break;
    case DType::kInt8: a->mutable_span<int8_t>()[i] = static_cast<int8_t>(x); break;
    case DType::kInt16: a->mutable_span<int16_t>()[i] = static_cast<int16_t>(x); break;
    case DType::kInt32:
      a->mutable_span<int32_t>()[i] = static_cast<int32_t>(v.is_null() ? 0 : v.get<int64_t>());
      break;
    case DType::kInt64: a->mutable_span<int64_t>()[i] = v.is_null() ? 0 : v.get<int64_t>(); break;
    case DType::kFloat16: a->mutable_span<Float16>()[i] = Float16::from_float(static_cast<float>(x)); break;
    case DType::kFloat32: a->mutable_span<float>()[i] = static_cast<float>(x); break;
    case DType::kFloat64: a->mutable_span<double>()[i] = x; break;
    default: throw InvalidArgument("unsupported dtype");
  }
}

ColumnInput column_input(const ColumnSpec& spec, const json& rows) {
  ColumnInput in;
  const int64_t n = static_cast<int64_t>(rows.size());
  std::vector<bool> valid(n, true);
  bool any_null = false;
  for (int64_t r = 0; r < n; ++r) {
    if (rows[r].is_null()) valid[r] = false, any_null = true;
  }
  if (any_null) in.validity = Array::from_bools(valid, {n});
  switch (spec.kind) {
    case ColumnSpec::Kind::kScalar:
      in.values = Array::zeros(spec.dtype, {n});
      for (int64_t r = 0; r < n; ++r) put(&in.values, r, rows[r]);
      break;
    case ColumnSpec::Kind::kString:
      for (const auto& v : rows) in.strings.push_back(v.is_null() ? "" : v.get<std::string>());
      break;
    case ColumnSpec::Kind::kBinary:
      for (const auto& v : rows) in.strings.push_back(v.is_null() ? "" : unhex(v.get<std::string>()));
      break;
    case ColumnSpec::Kind::kImage:
      for (const auto& v : rows) {
        in.strings.push_back(v.is_null() ? "" : unhex(v["bytes"].get<std::string>()));
        in.paths.push_back(v.is_null() ? "" : v["path"].get<std::string>());
      }
      break;
    case ColumnSpec::Kind::kStringList: {
      std::vector<int64_t> offsets{0};
      for (const auto& v : rows) {
        if (!v.is_null()) {
          for (const auto& x : v) in.strings.push_back(x.get<std::string>());
        }
        offsets.push_back(static_cast<int64_t>(in.strings.size()));
      }
      in.offsets = Array::from_vector<int64_t>(offsets, {n + 1});
      break;
    }
    case ColumnSpec::Kind::kList: {
      std::vector<int64_t> offsets{0};
      int64_t total = 0;
      for (const auto& v : rows) offsets.push_back(total += v.is_null() ? 0 : static_cast<int64_t>(v.size()));
      in.values = Array::zeros(spec.dtype, {total});
      int64_t k = 0;
      for (const auto& v : rows) {
        if (v.is_null()) continue;
        for (const auto& x : v) put(&in.values, k++, x);
      }
      in.offsets = Array::from_vector<int64_t>(offsets, {n + 1});
      break;
    }
  }
  return in;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: parquet_write_tool SPEC.json\n");
    return 2;
  }
  try {
    std::ifstream in(argv[1]);
    const json spec = json::parse(in);
    std::vector<ColumnSpec> columns;
    for (const auto& c : spec["columns"]) {
      ColumnSpec s;
      s.name = c["name"];
      const std::string kind = c["kind"];
      s.kind = kind == "scalar"        ? ColumnSpec::Kind::kScalar
               : kind == "string"      ? ColumnSpec::Kind::kString
               : kind == "binary"      ? ColumnSpec::Kind::kBinary
               : kind == "list"        ? ColumnSpec::Kind::kList
               : kind == "string_list" ? ColumnSpec::Kind::kStringList
                                       : ColumnSpec::Kind::kImage;
      if (c.contains("dtype")) s.dtype = *dtype_from_name(c["dtype"].get<std::string>());
      s.list_length = c.value("list_length", -1);
      s.nullable = c.value("nullable", true);
      columns.push_back(s);
    }
    WriterOptions options;
    const std::string codec = spec.value("codec", "SNAPPY");
    options.codec = codec == "NONE"   ? Codec::kUncompressed
                    : codec == "ZSTD" ? Codec::kZstd
                    : codec == "GZIP" ? Codec::kGzip
                                      : Codec::kSnappy;
    options.dictionary = spec.value("dictionary", true);
    options.data_page_size = spec.value("page_size", size_t{1} << 20);
    if (spec.value("huggingface", false)) {
      options.key_value_metadata.push_back({"huggingface", ParquetWriter::huggingface_metadata(columns)});
    }
    ParquetWriter writer(spec["path"], columns, options);
    for (const auto& group : spec["row_groups"]) {
      std::vector<ColumnInput> inputs;
      for (const auto& c : columns) inputs.push_back(column_input(c, group[c.name]));
      writer.write_row_group(inputs);
    }
    writer.close();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "parquet_write_tool: %s\n", e.what());
    return 1;
  }
  return 0;
}
