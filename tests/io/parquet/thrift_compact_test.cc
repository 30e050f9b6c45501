#include "fluxvla/io/parquet/thrift_compact.h"

#include "fluxvla/core/error.h"
#include "test_support.h"

namespace fluxvla::io::parquet {
namespace {

class ThriftCompactTest : public testing::FluxvlaTest {};

TEST_F(ThriftCompactTest, RoundTripsFieldsWithShortAndLongDeltas) {
  ThriftCompactWriter w;
  w.struct_begin();
  w.i32_field(1, -5);
  w.i64_field(2, int64_t{1} << 40);
  w.binary_field(20, "hello");  // delta > 15: long form
  w.bool_field(21, true);
  w.list_begin(22, ThriftType::kI32, 20);  // size >= 15: long list header
  for (int i = 0; i < 20; ++i) w.write_i32(i * 1000);
  w.struct_end();
  const std::string bytes = w.take();

  ThriftCompactReader r(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size(), "test");
  r.struct_begin();
  auto f = r.field();
  EXPECT_EQ(f.id, 1);
  EXPECT_EQ(r.read_i32(), -5);
  f = r.field();
  EXPECT_EQ(f.id, 2);
  EXPECT_EQ(r.read_i64(), int64_t{1} << 40);
  f = r.field();
  EXPECT_EQ(f.id, 20);
  EXPECT_EQ(r.read_binary(), "hello");
  f = r.field();
  EXPECT_EQ(f.id, 21);
  EXPECT_TRUE(r.read_bool(f));
  f = r.field();
  EXPECT_EQ(f.id, 22);
  auto [type, n] = r.list_begin();
  EXPECT_EQ(type, ThriftType::kI32);
  ASSERT_EQ(n, 20u);
  for (int i = 0; i < 20; ++i) EXPECT_EQ(r.read_i32(), i * 1000);
  EXPECT_EQ(r.field().type, ThriftType::kStop);
  r.struct_end();
  EXPECT_EQ(r.remaining(), 0u);
}

TEST_F(ThriftCompactTest, SkipHandlesNestedContainers) {
  ThriftCompactWriter w;
  w.struct_begin();
  w.field(ThriftType::kStruct, 1);
  w.struct_begin();
  w.list_begin(1, ThriftType::kBinary, 2);
  w.write_binary("a");
  w.write_binary("bc");
  w.struct_end();
  w.i32_field(2, 7);
  w.struct_end();
  const std::string bytes = w.take();
  ThriftCompactReader r(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size(), "test");
  r.struct_begin();
  auto f = r.field();
  r.skip(f.type);
  f = r.field();
  EXPECT_EQ(f.id, 2);
  EXPECT_EQ(r.read_i32(), 7);
}

TEST_F(ThriftCompactTest, TruncationAndHostileInputAreErrors) {
  ThriftCompactWriter w;
  w.struct_begin();
  w.binary_field(1, "a long enough string");
  w.struct_end();
  const std::string bytes = w.take();
  for (size_t cut = 0; cut < bytes.size() - 1; ++cut) {
    ThriftCompactReader r(reinterpret_cast<const uint8_t*>(bytes.data()), cut, "footer");
    EXPECT_THROW(
        {
          r.struct_begin();
          auto f = r.field();
          r.skip(f.type);
          r.field();
        },
        FormatError)
        << cut;
  }
  // A list claiming 2^31 elements in 3 bytes.
  const uint8_t huge_list[] = {0xf5, 0xff, 0xff, 0xff, 0xff, 0x07};
  ThriftCompactReader r(huge_list, sizeof(huge_list), "footer");
  FLUXVLA_EXPECT_THROW_WITH(r.list_begin(), FormatError, "footer", "exceeds");
  // Structs nested beyond the limit.
  std::string deep(200, static_cast<char>(0x1c));  // field id +1, type struct, repeatedly
  ThriftCompactReader d(reinterpret_cast<const uint8_t*>(deep.data()), deep.size(), "footer");
  FLUXVLA_EXPECT_THROW_WITH(d.skip(ThriftType::kStruct), FormatError, "nested too deeply");
  const uint8_t bad_type[] = {0x1d};
  ThriftCompactReader b(bad_type, 1, "footer");
  b.struct_begin();
  FLUXVLA_EXPECT_THROW_WITH(b.field(), FormatError, "invalid thrift field type 13");
}

}  // namespace
}  // namespace fluxvla::io::parquet
