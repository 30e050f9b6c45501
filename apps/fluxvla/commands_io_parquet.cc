// `fluxvla io inspect FILE.parquet`: schema, row groups, encodings, codecs, key-value metadata,
// statistics and (with --rows) values, as text or JSON.
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "fluxvla/io/parquet/reader.h"
#include "io_inspect.h"

namespace fluxvla::app {
namespace {

using nlohmann::ordered_json;
using namespace fluxvla::io::parquet;

std::string hex(std::string_view bytes) {
  static const char* kDigits = "0123456789abcdef";
  std::string out;
  out.reserve(bytes.size() * 2);
  for (unsigned char c : bytes) {
    out.push_back(kDigits[c >> 4]);
    out.push_back(kDigits[c & 15]);
  }
  return out;
}

ordered_json number(double v) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  return v;
}

ordered_json slot_json(const ColumnData& c, int64_t slot) {
  if (c.validity && !c.validity->span<bool>()[slot]) return nullptr;
  if (c.is_byte_array) {
    const std::string_view b = c.bytes_at(slot);
    if (c.is_string) return std::string(b);
    return ordered_json{{"hex", hex(b)}};
  }
  switch (c.dtype) {
    case DType::kBool: return c.values.span<bool>()[slot];
    case DType::kFloat16:
    case DType::kBFloat16:
    case DType::kFloat32:
    case DType::kFloat64: return number(c.values.value_as_double(slot));
    case DType::kInt64: return c.values.span<int64_t>()[slot];
    default: return static_cast<int64_t>(c.values.value_as_double(slot));
  }
}

// Value of list element `index` at nesting `level` (level == number of list levels: a slot).
ordered_json element_json(const ColumnData& c, size_t level, int64_t index) {
  if (level == c.list_offsets.size()) return slot_json(c, index);
  if (c.list_validity[level] && !c.list_validity[level]->span<bool>()[index]) return nullptr;
  const auto offs = c.list_offsets[level].span<int64_t>();
  ordered_json out = ordered_json::array();
  for (int64_t i = offs[index]; i < offs[index + 1]; ++i) out.push_back(element_json(c, level + 1, i));
  return out;
}

std::string stat_text(const Statistics* s, const LeafColumn& leaf, bool max) {
  if (s == nullptr) return "";
  const auto& v =
      max ? (s->max_value ? s->max_value : s->legacy_max) : (s->min_value ? s->min_value : s->legacy_min);
  if (!v) return "";
  const std::string& b = *v;
  auto load = [&](auto tag) {
    decltype(tag) x{};
    std::memcpy(&x, b.data(), sizeof(x));
    return x;
  };
  switch (leaf.physical_type) {
    case PhysicalType::kInt32:
      if (b.size() == 4) return std::to_string(load(int32_t{}));
      break;
    case PhysicalType::kInt64:
      if (b.size() == 8) return std::to_string(load(int64_t{}));
      break;
    case PhysicalType::kFloat:
      if (b.size() == 4) return fmt::format("{}", load(float{}));
      break;
    case PhysicalType::kDouble:
      if (b.size() == 8) return fmt::format("{}", load(double{}));
      break;
    case PhysicalType::kBoolean:
      if (b.size() == 1) return b[0] ? "true" : "false";
      break;
    default:
      if (leaf.is_string) return b;
      return "0x" + hex(b);
  }
  return "0x" + hex(b);
}

std::vector<int> selected_leaves(const ParquetReader& reader, const std::vector<std::string>& names) {
  std::vector<int> out;
  const auto& leaves = reader.schema().leaves();
  if (names.empty()) {
    for (size_t i = 0; i < leaves.size(); ++i) out.push_back(static_cast<int>(i));
    return out;
  }
  for (const auto& name : names) {
    bool field_match = false;
    for (size_t i = 0; i < leaves.size(); ++i) {
      if (leaves[i].path[0] == name) {
        out.push_back(static_cast<int>(i));
        field_match = true;
      }
    }
    if (!field_match) out.push_back(reader.find_column(name));
  }
  return out;
}

}  // namespace

void inspect_parquet(const InspectOptions& options) {
  const auto reader = ParquetReader::open(options.path);
  const FileMetaData& meta = reader->metadata();
  const Schema& schema = reader->schema();
  const std::vector<int> leaves = selected_leaves(*reader, options.columns);

  ordered_json out;
  out["format"] = "parquet";
  out["path"] = options.path;
  out["file_size"] = reader->file_size();
  out["num_rows"] = meta.num_rows;
  out["created_by"] = meta.created_by.value_or("");
  out["format_version"] = meta.version;
  ordered_json fields = ordered_json::array();
  for (int f : schema.fields()) {
    const SchemaNode& node = schema.nodes()[f];
    fields.push_back({{"name", node.element.name},
                      {"type", schema.describe(f)},
                      {"nullable", node.element.repetition == Repetition::kOptional}});
  }
  out["schema"] = fields;
  ordered_json columns = ordered_json::array();
  for (int leaf : leaves) {
    const LeafColumn& l = schema.leaves()[leaf];
    columns.push_back({{"name", l.name},
                       {"physical_type", to_string(l.physical_type)},
                       {"dtype", l.kind == LeafKind::kByteArray ? (l.is_string ? "string" : "binary")
                                                                : std::string(dtype_name(l.dtype))},
                       {"max_definition_level", l.max_def},
                       {"max_repetition_level", l.max_rep}});
  }
  out["columns"] = columns;
  ordered_json groups = ordered_json::array();
  for (int g = 0; g < reader->num_row_groups(); ++g) {
    ordered_json group;
    group["num_rows"] = reader->row_group_num_rows(g);
    group["total_byte_size"] = meta.row_groups[g].total_byte_size;
    ordered_json chunks = ordered_json::array();
    for (int leaf : leaves) {
      const ColumnMetaData& cm = *meta.row_groups[g].columns[leaf].meta_data;
      ordered_json chunk;
      chunk["column"] = schema.leaves()[leaf].name;
      chunk["codec"] = to_string(cm.codec);
      ordered_json encodings = ordered_json::array();
      for (Encoding e : cm.encodings) encodings.push_back(to_string(e));
      chunk["encodings"] = encodings;
      const auto pages = reader->inspect_pages(g, leaf);
      chunk["pages"] = pages.page_types;
      chunk["page_encodings"] = pages.encodings;
      chunk["compressed_bytes"] = cm.total_compressed_size;
      chunk["uncompressed_bytes"] = cm.total_uncompressed_size;
      const Statistics* stats = reader->statistics(g, leaf);
      if (stats) {
        chunk["statistics"] = {
            {"min", stat_text(stats, schema.leaves()[leaf], false)},
            {"max", stat_text(stats, schema.leaves()[leaf], true)},
            {"null_count", stats->null_count ? ordered_json(*stats->null_count) : ordered_json(nullptr)}};
      }
      chunks.push_back(chunk);
    }
    group["columns"] = chunks;
    groups.push_back(group);
  }
  out["row_groups"] = groups;
  ordered_json kv = ordered_json::object();
  for (const auto& entry : meta.key_value_metadata) kv[entry.key] = entry.value.value_or("");
  out["key_value_metadata"] = kv;
  if (options.rows > 0) {
    ordered_json values = ordered_json::object();
    for (int leaf : leaves) {
      const ColumnData data = reader->read_column(leaf);
      ordered_json rows = ordered_json::array();
      const int64_t n = std::min<int64_t>(options.rows, data.num_rows);
      for (int64_t r = 0; r < n; ++r) rows.push_back(element_json(data, 0, r));
      values[data.name] = rows;
    }
    out["values"] = values;
  }

  if (options.json) {
    std::printf("%s\n", out.dump(2).c_str());
    return;
  }
  std::printf("%s: Parquet, %lld rows, %d row groups, %lld bytes, created by %s\n", options.path.c_str(),
              static_cast<long long>(meta.num_rows), reader->num_row_groups(),
              static_cast<long long>(reader->file_size()), meta.created_by.value_or("?").c_str());
  std::printf("schema:\n");
  for (const auto& f : fields) {
    std::printf("  %-32s %s%s\n", f["name"].get<std::string>().c_str(), f["type"].get<std::string>().c_str(),
                f["nullable"].get<bool>() ? "" : " (required)");
  }
  for (int g = 0; g < reader->num_row_groups(); ++g) {
    std::printf("row group %d: %lld rows\n", g, static_cast<long long>(reader->row_group_num_rows(g)));
    for (const auto& c : groups[g]["columns"]) {
      std::string encodings;
      for (const auto& e : c["page_encodings"])
        encodings += (encodings.empty() ? "" : ",") + e.get<std::string>();
      std::string stats;
      if (c.contains("statistics")) {
        stats = fmt::format(" min={} max={}", c["statistics"]["min"].get<std::string>(),
                            c["statistics"]["max"].get<std::string>());
      }
      std::printf("  %-40s %-8s %-28s %8lld B%s\n", c["column"].get<std::string>().c_str(),
                  c["codec"].get<std::string>().c_str(), encodings.c_str(),
                  static_cast<long long>(c["compressed_bytes"].get<int64_t>()), stats.c_str());
    }
  }
  if (!kv.empty()) {
    std::printf("key-value metadata:\n");
    for (const auto& [k, v] : kv.items()) {
      std::string text = v.get<std::string>();
      if (text.size() > 200) text = text.substr(0, 197) + "...";
      std::printf("  %s: %s\n", k.c_str(), text.c_str());
    }
  }
  if (options.rows > 0) {
    std::printf("first %lld rows:\n", static_cast<long long>(options.rows));
    for (const auto& [name, rows] : out["values"].items()) {
      std::printf("  %s: %s\n", name.c_str(), rows.dump().c_str());
    }
  }
}

}  // namespace fluxvla::app
