#include "fluxvla/io/parquet/metadata.h"

#include <fmt/format.h>

#include "fluxvla/io/parquet/thrift_compact.h"

namespace fluxvla::io::parquet {
namespace {

using Reader = ThriftCompactReader;
using Field = ThriftCompactReader::FieldHeader;

template <class Fn>
void read_struct(Reader& r, Fn&& on_field) {
  r.struct_begin();
  for (;;) {
    const Field h = r.field();
    if (h.type == ThriftType::kStop) break;
    if (!on_field(h)) r.skip(h.type);
  }
  r.struct_end();
}

void expect(Reader& r, const Field& h, ThriftType type, const char* name) {
  const bool is_bool = type == ThriftType::kBoolTrue || type == ThriftType::kBoolFalse;
  const bool got_bool = h.type == ThriftType::kBoolTrue || h.type == ThriftType::kBoolFalse;
  if (is_bool ? !got_bool : h.type != type) {
    r.fail(fmt::format("field '{}' (id {}) has thrift type {}, expected {}", name, h.id,
                       static_cast<int>(h.type), static_cast<int>(type)));
  }
}

template <class E>
E read_enum(Reader& r, const Field& h, const char* name, int32_t max_value) {
  expect(r, h, ThriftType::kI32, name);
  const int32_t v = r.read_i32();
  if (v < 0 || v > max_value) r.fail(fmt::format("field '{}' has invalid value {}", name, v));
  return static_cast<E>(v);
}

int32_t read_i32(Reader& r, const Field& h, const char* name) {
  expect(r, h, ThriftType::kI32, name);
  return r.read_i32();
}

int64_t read_i64(Reader& r, const Field& h, const char* name) {
  expect(r, h, ThriftType::kI64, name);
  return r.read_i64();
}

std::string read_string(Reader& r, const Field& h, const char* name) {
  expect(r, h, ThriftType::kBinary, name);
  return r.read_binary();
}

template <class Fn>
void read_list(Reader& r, const Field& h, const char* name, ThriftType element, Fn&& read_element) {
  expect(r, h, ThriftType::kList, name);
  auto [type, n] = r.list_begin();
  if (type != element)
    r.fail(fmt::format("list '{}' has element type {}, expected {}", name, static_cast<int>(type),
                       static_cast<int>(element)));
  for (uint32_t i = 0; i < n; ++i) read_element();
}

LogicalType parse_logical_type(Reader& r) {
  LogicalType out;
  read_struct(r, [&](const Field& h) {
    using K = LogicalType::Kind;
    if (h.type != ThriftType::kStruct) return false;
    switch (h.id) {
      case 1: out.kind = K::kString; break;
      case 2: out.kind = K::kMap; break;
      case 3: out.kind = K::kList; break;
      case 4: out.kind = K::kEnum; break;
      case 5: out.kind = K::kDecimal; break;
      case 6: out.kind = K::kDate; break;
      case 7: out.kind = K::kTime; break;
      case 8: out.kind = K::kTimestamp; break;
      case 10:
        out.kind = K::kInteger;
        read_struct(r, [&](const Field& f) {
          if (f.id == 1 && f.type == ThriftType::kByte) {
            out.int_bit_width = r.read_byte();
            return true;
          }
          if (f.id == 2) {
            expect(r, f, ThriftType::kBoolTrue, "isSigned");
            out.int_signed = r.read_bool(f);
            return true;
          }
          return false;
        });
        return true;
      case 12: out.kind = K::kJson; break;
      case 14: out.kind = K::kUuid; break;
      case 15: out.kind = K::kFloat16; break;
      default: out.kind = K::kOther; break;
    }
    r.skip(h.type);
    return true;
  });
  return out;
}

SchemaElement parse_schema_element(Reader& r) {
  SchemaElement e;
  bool has_name = false;
  read_struct(r, [&](const Field& h) {
    switch (h.id) {
      case 1: e.type = read_enum<PhysicalType>(r, h, "type", 7); return true;
      case 2: e.type_length = read_i32(r, h, "type_length"); return true;
      case 3: e.repetition = read_enum<Repetition>(r, h, "repetition_type", 2); return true;
      case 4:
        e.name = read_string(r, h, "name");
        has_name = true;
        return true;
      case 5: e.num_children = read_i32(r, h, "num_children"); return true;
      case 6: e.converted_type = static_cast<ConvertedType>(read_i32(r, h, "converted_type")); return true;
      case 10:
        expect(r, h, ThriftType::kStruct, "logicalType");
        e.logical_type = parse_logical_type(r);
        return true;
      default: return false;
    }
  });
  if (!has_name) r.fail("schema element without a name");
  return e;
}

Statistics parse_statistics(Reader& r) {
  Statistics s;
  read_struct(r, [&](const Field& h) {
    switch (h.id) {
      case 1: s.legacy_max = read_string(r, h, "max"); return true;
      case 2: s.legacy_min = read_string(r, h, "min"); return true;
      case 3: s.null_count = read_i64(r, h, "null_count"); return true;
      case 4: s.distinct_count = read_i64(r, h, "distinct_count"); return true;
      case 5: s.max_value = read_string(r, h, "max_value"); return true;
      case 6: s.min_value = read_string(r, h, "min_value"); return true;
      default: return false;
    }
  });
  return s;
}

KeyValue parse_key_value(Reader& r) {
  KeyValue kv;
  read_struct(r, [&](const Field& h) {
    if (h.id == 1) {
      kv.key = read_string(r, h, "key");
      return true;
    }
    if (h.id == 2) {
      kv.value = read_string(r, h, "value");
      return true;
    }
    return false;
  });
  return kv;
}

ColumnMetaData parse_column_metadata(Reader& r) {
  ColumnMetaData m;
  read_struct(r, [&](const Field& h) {
    switch (h.id) {
      case 1: m.type = read_enum<PhysicalType>(r, h, "type", 7); return true;
      case 2:
        read_list(r, h, "encodings", ThriftType::kI32,
                  [&] { m.encodings.push_back(static_cast<Encoding>(r.read_i32())); });
        return true;
      case 3:
        read_list(r, h, "path_in_schema", ThriftType::kBinary,
                  [&] { m.path_in_schema.push_back(r.read_binary()); });
        return true;
      case 4: m.codec = read_enum<Codec>(r, h, "codec", 7); return true;
      case 5: m.num_values = read_i64(r, h, "num_values"); return true;
      case 6: m.total_uncompressed_size = read_i64(r, h, "total_uncompressed_size"); return true;
      case 7: m.total_compressed_size = read_i64(r, h, "total_compressed_size"); return true;
      case 9: m.data_page_offset = read_i64(r, h, "data_page_offset"); return true;
      case 11: m.dictionary_page_offset = read_i64(r, h, "dictionary_page_offset"); return true;
      case 12:
        expect(r, h, ThriftType::kStruct, "statistics");
        m.statistics = parse_statistics(r);
        return true;
      default: return false;
    }
  });
  return m;
}

ColumnChunk parse_column_chunk(Reader& r) {
  ColumnChunk c;
  read_struct(r, [&](const Field& h) {
    switch (h.id) {
      case 1: c.file_path = read_string(r, h, "file_path"); return true;
      case 2: c.file_offset = read_i64(r, h, "file_offset"); return true;
      case 3:
        expect(r, h, ThriftType::kStruct, "meta_data");
        c.meta_data = parse_column_metadata(r);
        return true;
      default: return false;
    }
  });
  return c;
}

RowGroup parse_row_group(Reader& r) {
  RowGroup g;
  read_struct(r, [&](const Field& h) {
    switch (h.id) {
      case 1:
        read_list(r, h, "columns", ThriftType::kStruct, [&] { g.columns.push_back(parse_column_chunk(r)); });
        return true;
      case 2: g.total_byte_size = read_i64(r, h, "total_byte_size"); return true;
      case 3: g.num_rows = read_i64(r, h, "num_rows"); return true;
      case 6: g.total_compressed_size = read_i64(r, h, "total_compressed_size"); return true;
      default: return false;
    }
  });
  return g;
}

// ---- writing ----

void write_statistics(ThriftCompactWriter& w, const Statistics& s) {
  w.struct_begin();
  if (s.legacy_max) w.binary_field(1, *s.legacy_max);
  if (s.legacy_min) w.binary_field(2, *s.legacy_min);
  if (s.null_count) w.i64_field(3, *s.null_count);
  if (s.distinct_count) w.i64_field(4, *s.distinct_count);
  if (s.max_value) w.binary_field(5, *s.max_value);
  if (s.min_value) w.binary_field(6, *s.min_value);
  w.struct_end();
}

void write_logical_type(ThriftCompactWriter& w, const LogicalType& t) {
  using K = LogicalType::Kind;
  int16_t id = 0;
  switch (t.kind) {
    case K::kString: id = 1; break;
    case K::kMap: id = 2; break;
    case K::kList: id = 3; break;
    case K::kInteger: id = 10; break;
    case K::kJson: id = 12; break;
    case K::kFloat16: id = 15; break;
    default: return;
  }
  w.field(ThriftType::kStruct, 10);
  w.struct_begin();
  w.field(ThriftType::kStruct, id);
  w.struct_begin();
  if (t.kind == K::kInteger) {
    w.field(ThriftType::kByte, 1);
    w.write_byte(static_cast<uint8_t>(t.int_bit_width));
    w.bool_field(2, t.int_signed);
  }
  w.struct_end();
  w.struct_end();
}

}  // namespace

FileMetaData parse_file_metadata(const uint8_t* data, size_t size, const std::string& context) {
  Reader r(data, size, context);
  FileMetaData m;
  bool has_schema = false;
  read_struct(r, [&](const Field& h) {
    switch (h.id) {
      case 1: m.version = read_i32(r, h, "version"); return true;
      case 2:
        read_list(r, h, "schema", ThriftType::kStruct, [&] { m.schema.push_back(parse_schema_element(r)); });
        has_schema = true;
        return true;
      case 3: m.num_rows = read_i64(r, h, "num_rows"); return true;
      case 4:
        read_list(r, h, "row_groups", ThriftType::kStruct,
                  [&] { m.row_groups.push_back(parse_row_group(r)); });
        return true;
      case 5:
        read_list(r, h, "key_value_metadata", ThriftType::kStruct,
                  [&] { m.key_value_metadata.push_back(parse_key_value(r)); });
        return true;
      case 6: m.created_by = read_string(r, h, "created_by"); return true;
      case 7: m.has_column_orders = true; return false;  // skipped: only TYPE_ORDER exists
      case 8: r.fail("encrypted Parquet files are not supported");
      default: return false;
    }
  });
  if (!has_schema || m.schema.empty()) r.fail("file metadata has no schema");
  if (m.num_rows < 0) r.fail(fmt::format("negative num_rows {}", m.num_rows));
  return m;
}

PageHeader parse_page_header(const uint8_t* data, size_t size, const std::string& context,
                             size_t* header_size) {
  Reader r(data, size, context);
  PageHeader p;
  bool has_type = false;
  read_struct(r, [&](const Field& h) {
    switch (h.id) {
      case 1:
        p.type = read_enum<PageType>(r, h, "type", 3);
        has_type = true;
        return true;
      case 2: p.uncompressed_page_size = read_i32(r, h, "uncompressed_page_size"); return true;
      case 3: p.compressed_page_size = read_i32(r, h, "compressed_page_size"); return true;
      case 4: p.crc = read_i32(r, h, "crc"); return true;
      case 5: {
        expect(r, h, ThriftType::kStruct, "data_page_header");
        DataPageHeader d;
        read_struct(r, [&](const Field& f) {
          switch (f.id) {
            case 1: d.num_values = read_i32(r, f, "num_values"); return true;
            case 2: d.encoding = static_cast<Encoding>(read_i32(r, f, "encoding")); return true;
            case 3:
              d.definition_level_encoding =
                  static_cast<Encoding>(read_i32(r, f, "definition_level_encoding"));
              return true;
            case 4:
              d.repetition_level_encoding =
                  static_cast<Encoding>(read_i32(r, f, "repetition_level_encoding"));
              return true;
            case 5:
              expect(r, f, ThriftType::kStruct, "statistics");
              d.statistics = parse_statistics(r);
              return true;
            default: return false;
          }
        });
        p.data_page = d;
        return true;
      }
      case 7: {
        expect(r, h, ThriftType::kStruct, "dictionary_page_header");
        DictionaryPageHeader d;
        read_struct(r, [&](const Field& f) {
          switch (f.id) {
            case 1: d.num_values = read_i32(r, f, "num_values"); return true;
            case 2: d.encoding = static_cast<Encoding>(read_i32(r, f, "encoding")); return true;
            case 3:
              expect(r, f, ThriftType::kBoolTrue, "is_sorted");
              d.is_sorted = r.read_bool(f);
              return true;
            default: return false;
          }
        });
        p.dictionary_page = d;
        return true;
      }
      case 8: {
        expect(r, h, ThriftType::kStruct, "data_page_header_v2");
        DataPageHeaderV2 d;
        read_struct(r, [&](const Field& f) {
          switch (f.id) {
            case 1: d.num_values = read_i32(r, f, "num_values"); return true;
            case 2: d.num_nulls = read_i32(r, f, "num_nulls"); return true;
            case 3: d.num_rows = read_i32(r, f, "num_rows"); return true;
            case 4: d.encoding = static_cast<Encoding>(read_i32(r, f, "encoding")); return true;
            case 5:
              d.definition_levels_byte_length = read_i32(r, f, "definition_levels_byte_length");
              return true;
            case 6:
              d.repetition_levels_byte_length = read_i32(r, f, "repetition_levels_byte_length");
              return true;
            case 7:
              expect(r, f, ThriftType::kBoolTrue, "is_compressed");
              d.is_compressed = r.read_bool(f);
              return true;
            default: return false;
          }
        });
        p.data_page_v2 = d;
        return true;
      }
      default: return false;
    }
  });
  if (!has_type) r.fail("page header without a type");
  if (p.compressed_page_size < 0 || p.uncompressed_page_size < 0) {
    r.fail(fmt::format("negative page size (compressed {}, uncompressed {})", p.compressed_page_size,
                       p.uncompressed_page_size));
  }
  *header_size = r.position();
  return p;
}

std::string serialize_file_metadata(const FileMetaData& m) {
  ThriftCompactWriter w;
  w.struct_begin();
  w.i32_field(1, m.version);
  w.list_begin(2, ThriftType::kStruct, static_cast<uint32_t>(m.schema.size()));
  for (const auto& e : m.schema) {
    w.struct_begin();
    if (e.type) w.i32_field(1, static_cast<int32_t>(*e.type));
    if (e.type == PhysicalType::kFixedLenByteArray) w.i32_field(2, e.type_length);
    if (e.repetition) w.i32_field(3, static_cast<int32_t>(*e.repetition));
    w.binary_field(4, e.name);
    if (!e.type) w.i32_field(5, e.num_children);
    if (e.converted_type) w.i32_field(6, static_cast<int32_t>(*e.converted_type));
    write_logical_type(w, e.logical_type);
    w.struct_end();
  }
  w.i64_field(3, m.num_rows);
  w.list_begin(4, ThriftType::kStruct, static_cast<uint32_t>(m.row_groups.size()));
  for (const auto& g : m.row_groups) {
    w.struct_begin();
    w.list_begin(1, ThriftType::kStruct, static_cast<uint32_t>(g.columns.size()));
    for (const auto& c : g.columns) {
      w.struct_begin();
      w.i64_field(2, c.file_offset);
      if (c.meta_data) {
        const ColumnMetaData& cm = *c.meta_data;
        w.field(ThriftType::kStruct, 3);
        w.struct_begin();
        w.i32_field(1, static_cast<int32_t>(cm.type));
        w.list_begin(2, ThriftType::kI32, static_cast<uint32_t>(cm.encodings.size()));
        for (Encoding e : cm.encodings) w.write_i32(static_cast<int32_t>(e));
        w.list_begin(3, ThriftType::kBinary, static_cast<uint32_t>(cm.path_in_schema.size()));
        for (const auto& p : cm.path_in_schema) w.write_binary(p);
        w.i32_field(4, static_cast<int32_t>(cm.codec));
        w.i64_field(5, cm.num_values);
        w.i64_field(6, cm.total_uncompressed_size);
        w.i64_field(7, cm.total_compressed_size);
        w.i64_field(9, cm.data_page_offset);
        if (cm.dictionary_page_offset) w.i64_field(11, *cm.dictionary_page_offset);
        if (cm.statistics) {
          w.field(ThriftType::kStruct, 12);
          write_statistics(w, *cm.statistics);
        }
        w.struct_end();
      }
      w.struct_end();
    }
    w.i64_field(2, g.total_byte_size);
    w.i64_field(3, g.num_rows);
    if (g.total_compressed_size) w.i64_field(6, *g.total_compressed_size);
    w.struct_end();
  }
  if (!m.key_value_metadata.empty()) {
    w.list_begin(5, ThriftType::kStruct, static_cast<uint32_t>(m.key_value_metadata.size()));
    for (const auto& kv : m.key_value_metadata) {
      w.struct_begin();
      w.binary_field(1, kv.key);
      if (kv.value) w.binary_field(2, *kv.value);
      w.struct_end();
    }
  }
  if (m.created_by) w.binary_field(6, *m.created_by);
  if (m.has_column_orders) {
    // One TYPE_ORDER (an empty TypeDefinedOrder struct, union field 1) per leaf column.
    size_t leaves = 0;
    for (const auto& e : m.schema) leaves += e.type.has_value();
    w.list_begin(7, ThriftType::kStruct, static_cast<uint32_t>(leaves));
    for (size_t i = 0; i < leaves; ++i) {
      w.struct_begin();
      w.field(ThriftType::kStruct, 1);
      w.struct_begin();
      w.struct_end();
      w.struct_end();
    }
  }
  w.struct_end();
  return w.take();
}

std::string serialize_page_header(const PageHeader& p) {
  ThriftCompactWriter w;
  w.struct_begin();
  w.i32_field(1, static_cast<int32_t>(p.type));
  w.i32_field(2, p.uncompressed_page_size);
  w.i32_field(3, p.compressed_page_size);
  if (p.crc) w.i32_field(4, *p.crc);
  if (p.data_page) {
    w.field(ThriftType::kStruct, 5);
    w.struct_begin();
    w.i32_field(1, p.data_page->num_values);
    w.i32_field(2, static_cast<int32_t>(p.data_page->encoding));
    w.i32_field(3, static_cast<int32_t>(p.data_page->definition_level_encoding));
    w.i32_field(4, static_cast<int32_t>(p.data_page->repetition_level_encoding));
    if (p.data_page->statistics) {
      w.field(ThriftType::kStruct, 5);
      write_statistics(w, *p.data_page->statistics);
    }
    w.struct_end();
  }
  if (p.dictionary_page) {
    w.field(ThriftType::kStruct, 7);
    w.struct_begin();
    w.i32_field(1, p.dictionary_page->num_values);
    w.i32_field(2, static_cast<int32_t>(p.dictionary_page->encoding));
    w.bool_field(3, p.dictionary_page->is_sorted);
    w.struct_end();
  }
  if (p.data_page_v2) {
    const DataPageHeaderV2& d = *p.data_page_v2;
    w.field(ThriftType::kStruct, 8);
    w.struct_begin();
    w.i32_field(1, d.num_values);
    w.i32_field(2, d.num_nulls);
    w.i32_field(3, d.num_rows);
    w.i32_field(4, static_cast<int32_t>(d.encoding));
    w.i32_field(5, d.definition_levels_byte_length);
    w.i32_field(6, d.repetition_levels_byte_length);
    w.bool_field(7, d.is_compressed);
    w.struct_end();
  }
  w.struct_end();
  return w.take();
}

const char* to_string(PhysicalType t) {
  switch (t) {
    case PhysicalType::kBoolean: return "BOOLEAN";
    case PhysicalType::kInt32: return "INT32";
    case PhysicalType::kInt64: return "INT64";
    case PhysicalType::kInt96: return "INT96";
    case PhysicalType::kFloat: return "FLOAT";
    case PhysicalType::kDouble: return "DOUBLE";
    case PhysicalType::kByteArray: return "BYTE_ARRAY";
    case PhysicalType::kFixedLenByteArray: return "FIXED_LEN_BYTE_ARRAY";
  }
  return "?";
}

const char* to_string(Encoding e) {
  switch (e) {
    case Encoding::kPlain: return "PLAIN";
    case Encoding::kPlainDictionary: return "PLAIN_DICTIONARY";
    case Encoding::kRle: return "RLE";
    case Encoding::kBitPacked: return "BIT_PACKED";
    case Encoding::kDeltaBinaryPacked: return "DELTA_BINARY_PACKED";
    case Encoding::kDeltaLengthByteArray: return "DELTA_LENGTH_BYTE_ARRAY";
    case Encoding::kDeltaByteArray: return "DELTA_BYTE_ARRAY";
    case Encoding::kRleDictionary: return "RLE_DICTIONARY";
    case Encoding::kByteStreamSplit: return "BYTE_STREAM_SPLIT";
  }
  return "UNKNOWN";
}

const char* to_string(Codec c) {
  switch (c) {
    case Codec::kUncompressed: return "UNCOMPRESSED";
    case Codec::kSnappy: return "SNAPPY";
    case Codec::kGzip: return "GZIP";
    case Codec::kLzo: return "LZO";
    case Codec::kBrotli: return "BROTLI";
    case Codec::kLz4: return "LZ4";
    case Codec::kZstd: return "ZSTD";
    case Codec::kLz4Raw: return "LZ4_RAW";
  }
  return "UNKNOWN";
}

const char* to_string(Repetition r) {
  switch (r) {
    case Repetition::kRequired: return "REQUIRED";
    case Repetition::kOptional: return "OPTIONAL";
    case Repetition::kRepeated: return "REPEATED";
  }
  return "?";
}

const char* to_string(PageType t) {
  switch (t) {
    case PageType::kDataPage: return "DATA_PAGE";
    case PageType::kIndexPage: return "INDEX_PAGE";
    case PageType::kDictionaryPage: return "DICTIONARY_PAGE";
    case PageType::kDataPageV2: return "DATA_PAGE_V2";
  }
  return "?";
}

}  // namespace fluxvla::io::parquet
