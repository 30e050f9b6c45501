#include "fluxvla/io/parquet/schema.h"

#include "fluxvla/core/error.h"
#include "test_support.h"

namespace fluxvla::io::parquet {
namespace {

class SchemaTest : public testing::FluxvlaTest {};

SchemaElement group(const std::string& name, int children, Repetition rep,
                    std::optional<ConvertedType> ct = {}) {
  SchemaElement e;
  e.name = name;
  e.num_children = children;
  e.repetition = rep;
  e.converted_type = ct;
  if (ct == ConvertedType::kList) e.logical_type.kind = LogicalType::Kind::kList;
  return e;
}

SchemaElement leaf(const std::string& name, PhysicalType t, Repetition rep) {
  SchemaElement e;
  e.name = name;
  e.type = t;
  e.repetition = rep;
  return e;
}

TEST_F(SchemaTest, LevelsOfAThreeLevelList) {
  const std::vector<SchemaElement> elements = {
      group("schema", 2, Repetition::kRequired),
      group("action", 1, Repetition::kOptional, ConvertedType::kList),
      group("list", 1, Repetition::kRepeated),
      leaf("element", PhysicalType::kFloat, Repetition::kOptional),
      leaf("index", PhysicalType::kInt64, Repetition::kRequired),
  };
  const Schema s = Schema::build(elements, "f");
  ASSERT_EQ(s.leaves().size(), 2u);
  const LeafColumn& a = s.leaves()[0];
  EXPECT_EQ(a.name, "action.list.element");
  EXPECT_EQ(a.max_def, 3);
  EXPECT_EQ(a.max_rep, 1);
  EXPECT_EQ(a.repeated_def, (std::vector<int16_t>{2}));
  EXPECT_EQ(a.list_present_def, (std::vector<int16_t>{1}));
  EXPECT_EQ(a.dtype, DType::kFloat32);
  EXPECT_EQ(s.leaves()[1].max_def, 0);
  EXPECT_EQ(s.describe(s.fields()[0]), "list<float32>");
  EXPECT_EQ(s.describe(s.fields()[1]), "int64");
}

TEST_F(SchemaTest, MalformedTreesAreErrors) {
  FLUXVLA_EXPECT_THROW_WITH(Schema::build({group("schema", 3, Repetition::kRequired),
                                           leaf("a", PhysicalType::kInt32, Repetition::kRequired)},
                                          "x.parquet: schema"),
                            FormatError, "x.parquet: schema", "more children");
  FLUXVLA_EXPECT_THROW_WITH(Schema::build({group("schema", 1, Repetition::kRequired),
                                           leaf("a", PhysicalType::kInt32, Repetition::kRequired),
                                           leaf("b", PhysicalType::kInt32, Repetition::kRequired)},
                                          "s"),
                            FormatError, "tree uses 2");
  FLUXVLA_EXPECT_THROW_WITH(
      Schema::build({group("schema", 1, Repetition::kRequired), group("g", 0, Repetition::kOptional)}, "s"),
      FormatError, "group 'g' has 0 children");
  FLUXVLA_EXPECT_THROW_WITH(Schema::build({leaf("schema", PhysicalType::kInt32, Repetition::kRequired)}, "s"),
                            FormatError, "root is not a group");
  // Deep nesting is bounded.
  std::vector<SchemaElement> deep = {group("schema", 1, Repetition::kRequired)};
  for (int i = 0; i < 40; ++i) deep.push_back(group("g" + std::to_string(i), 1, Repetition::kOptional));
  deep.push_back(leaf("x", PhysicalType::kInt32, Repetition::kOptional));
  FLUXVLA_EXPECT_THROW_WITH(Schema::build(deep, "s"), FormatError, "nested too deeply");
}

}  // namespace
}  // namespace fluxvla::io::parquet
