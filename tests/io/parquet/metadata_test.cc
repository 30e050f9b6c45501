#include "fluxvla/io/parquet/metadata.h"

#include "fluxvla/core/error.h"
#include "fluxvla/io/parquet/thrift_compact.h"
#include "test_support.h"

namespace fluxvla::io::parquet {
namespace {

class MetadataTest : public testing::FluxvlaTest {};

FileMetaData sample() {
  FileMetaData m;
  m.version = 2;
  SchemaElement root;
  root.name = "schema";
  root.num_children = 1;
  SchemaElement leaf;
  leaf.name = "x";
  leaf.type = PhysicalType::kInt32;
  leaf.repetition = Repetition::kOptional;
  leaf.logical_type.kind = LogicalType::Kind::kInteger;
  leaf.logical_type.int_bit_width = 8;
  leaf.logical_type.int_signed = false;
  m.schema = {root, leaf};
  m.num_rows = 3;
  RowGroup g;
  g.num_rows = 3;
  ColumnChunk c;
  ColumnMetaData cm;
  cm.type = PhysicalType::kInt32;
  cm.encodings = {Encoding::kPlain, Encoding::kRle};
  cm.path_in_schema = {"x"};
  cm.codec = Codec::kZstd;
  cm.num_values = 3;
  cm.data_page_offset = 4;
  Statistics s;
  s.min_value = std::string("\x01\x00\x00\x00", 4);
  s.null_count = 1;
  cm.statistics = s;
  c.meta_data = cm;
  g.columns = {c};
  m.row_groups = {g};
  m.key_value_metadata = {{"huggingface", std::string("{}")}};
  m.created_by = "test";
  m.has_column_orders = true;
  return m;
}

TEST_F(MetadataTest, FileMetadataRoundTrips) {
  const std::string bytes = serialize_file_metadata(sample());
  const FileMetaData m =
      parse_file_metadata(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size(), "f");
  ASSERT_EQ(m.schema.size(), 2u);
  EXPECT_EQ(m.schema[1].logical_type.int_bit_width, 8);
  EXPECT_FALSE(m.schema[1].logical_type.int_signed);
  EXPECT_EQ(m.row_groups[0].columns[0].meta_data->codec, Codec::kZstd);
  EXPECT_EQ(*m.row_groups[0].columns[0].meta_data->statistics->null_count, 1);
  EXPECT_EQ(m.key_value_metadata[0].key, "huggingface");
  EXPECT_EQ(*m.created_by, "test");
  EXPECT_TRUE(m.has_column_orders);
  EXPECT_EQ(serialize_file_metadata(m), bytes);
}

TEST_F(MetadataTest, PageHeaderRoundTrips) {
  PageHeader p;
  p.type = PageType::kDataPageV2;
  p.uncompressed_page_size = 100;
  p.compressed_page_size = 50;
  p.data_page_v2 = DataPageHeaderV2{10, 2, 10, Encoding::kRleDictionary, 3, 4, false};
  const std::string bytes = serialize_page_header(p) + "trailing page data";
  size_t used = 0;
  const PageHeader q =
      parse_page_header(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size(), "page", &used);
  EXPECT_EQ(used, bytes.size() - 18);
  EXPECT_EQ(q.data_page_v2->num_nulls, 2);
  EXPECT_EQ(q.data_page_v2->encoding, Encoding::kRleDictionary);
  EXPECT_FALSE(q.data_page_v2->is_compressed);
}

TEST_F(MetadataTest, EveryTruncationOfTheFooterFailsCleanly) {
  const std::string bytes = serialize_file_metadata(sample());
  for (size_t cut = 0; cut < bytes.size(); ++cut) {
    EXPECT_THROW(
        parse_file_metadata(reinterpret_cast<const uint8_t*>(bytes.data()), cut, "x.parquet: footer"),
        FormatError)
        << "cut at " << cut;
  }
}

TEST_F(MetadataTest, InvalidEnumValuesAreNamed) {
  // A footer whose only schema element claims physical type 9 (valid: 0..7).
  ThriftCompactWriter w;
  w.struct_begin();
  w.list_begin(2, ThriftType::kStruct, 1);
  w.struct_begin();
  w.i32_field(1, 9);
  w.binary_field(4, "x");
  w.struct_end();
  w.struct_end();
  const std::string bytes = w.take();
  FLUXVLA_EXPECT_THROW_WITH(
      parse_file_metadata(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size(), "x.parquet: footer"),
      FormatError, "x.parquet: footer", "field 'type' has invalid value 9");
}

}  // namespace
}  // namespace fluxvla::io::parquet
