#include "fluxvla/core/config_value.h"

#include "test_support.h"

namespace fluxvla {
namespace {

class ConfigValueTest : public testing::FluxvlaTest {};

TEST_F(ConfigValueTest, KindsAndAccessors) {
  EXPECT_TRUE(ConfigValue().is_null());
  EXPECT_EQ(ConfigValue::integer(3).as_int(), 3);
  EXPECT_DOUBLE_EQ(ConfigValue::integer(3).as_float(), 3.0);  // ints widen to float
  EXPECT_EQ(ConfigValue::string("x").as_string(), "x");
  FLUXVLA_EXPECT_THROW_WITH(ConfigValue::string("224").as_int(), ConfigError, "expected int", "string",
                            "\"224\"");
  FLUXVLA_EXPECT_THROW_WITH(ConfigValue::floating(1.5).as_int(), ConfigError, "expected int", "float");
}

TEST_F(ConfigValueTest, MapKeepsInsertionOrderAndReplacesInPlace) {
  ConfigValue m = ConfigValue::map();
  m.set("b", ConfigValue::integer(1));
  m.set("a", ConfigValue::integer(2));
  m.set("b", ConfigValue::integer(3));
  EXPECT_EQ(m.keys(), (std::vector<std::string>{"b", "a"}));
  EXPECT_EQ(m.find("b")->as_int(), 3);
  EXPECT_TRUE(m.erase("b"));
  EXPECT_FALSE(m.erase("b"));
  EXPECT_EQ(m.size(), 1u);
  EXPECT_EQ(m.find("zzz"), nullptr);
}

TEST_F(ConfigValueTest, EqualityIgnoresOriginButNotKind) {
  ConfigValue a = ConfigValue::integer(1);
  ConfigValue b = ConfigValue::integer(1);
  b.set_origin({"x.yaml", 3, 4});
  EXPECT_EQ(a, b);
  EXPECT_NE(ConfigValue::integer(1), ConfigValue::floating(1.0));
  EXPECT_NE(ConfigValue::list({ConfigValue::integer(1)}), ConfigValue::list({ConfigValue::integer(2)}));
}

TEST_F(ConfigValueTest, DescribeQuotesStringsAndTruncates) {
  EXPECT_EQ(ConfigValue::string("224").describe(), "\"224\"");
  EXPECT_EQ(ConfigValue::list({ConfigValue::integer(1), ConfigValue::integer(2)}).describe(), "[1, 2]");
  ConfigValue::List many(100, ConfigValue::integer(12345));
  EXPECT_LE(ConfigValue::list(many).describe().size(), 60u);
}

TEST_F(ConfigValueTest, OriginText) {
  EXPECT_EQ((ConfigOrigin{"a.yaml", 12, 3}).to_string(), "a.yaml:12:3");
  EXPECT_EQ((ConfigOrigin{"a.yaml", 0, 0}).to_string(), "a.yaml");
  EXPECT_EQ(ConfigOrigin{}.to_string(), "");
}

}  // namespace
}  // namespace fluxvla
