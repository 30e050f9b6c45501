#include "fluxvla/core/config_io.h"

#include <cmath>
#include <nlohmann/json.hpp>

#include "fluxvla/core/rng.h"
#include "test_support.h"

namespace fluxvla {
namespace {

class ConfigIoTest : public testing::FluxvlaTest {};

TEST_F(ConfigIoTest, PlainScalarsFollowYaml12CoreSchema) {
  EXPECT_TRUE(resolve_plain_scalar("~").is_null());
  EXPECT_TRUE(resolve_plain_scalar("null").is_null());
  EXPECT_EQ(resolve_plain_scalar("True"), ConfigValue::boolean(true));
  EXPECT_EQ(resolve_plain_scalar("false"), ConfigValue::boolean(false));
  EXPECT_EQ(resolve_plain_scalar("yes"), ConfigValue::string("yes"));  // YAML 1.1 bool, 1.2 string
  EXPECT_EQ(resolve_plain_scalar("-42"), ConfigValue::integer(-42));
  EXPECT_EQ(resolve_plain_scalar("+5"), ConfigValue::integer(5));
  EXPECT_EQ(resolve_plain_scalar("0x1F"), ConfigValue::integer(31));
  EXPECT_EQ(resolve_plain_scalar("0o17"), ConfigValue::integer(15));
  EXPECT_EQ(resolve_plain_scalar("1e-4"), ConfigValue::floating(1e-4));
  EXPECT_EQ(resolve_plain_scalar("2.5E+3"), ConfigValue::floating(2500.0));
  EXPECT_EQ(resolve_plain_scalar(".5"), ConfigValue::floating(0.5));
  EXPECT_TRUE(std::isinf(resolve_plain_scalar("-.inf").as_float()));
  EXPECT_TRUE(std::isnan(resolve_plain_scalar(".nan").as_float()));
  EXPECT_EQ(resolve_plain_scalar("99999999999999999999"), ConfigValue::string("99999999999999999999"));
  EXPECT_EQ(resolve_plain_scalar("1.2.3"), ConfigValue::string("1.2.3"));
}

TEST_F(ConfigIoTest, QuotedScalarsStayStrings) {
  const ConfigValue v = parse_yaml("a: \"224\"\nb: 'true'\nc: 224\nd:\n");
  EXPECT_EQ(*v.find("a"), ConfigValue::string("224"));
  EXPECT_EQ(*v.find("b"), ConfigValue::string("true"));
  EXPECT_EQ(*v.find("c"), ConfigValue::integer(224));
  EXPECT_TRUE(v.find("d")->is_null());
}

TEST_F(ConfigIoTest, OriginsPointAtLines) {
  const ConfigValue v = parse_yaml("model:\n  width: 3\n", "m.yaml");
  EXPECT_EQ(v.find("model")->find("width")->origin().to_string(), "m.yaml:2:10");
}

TEST_F(ConfigIoTest, SyntaxErrorsNameFileAndLine) {
  FLUXVLA_EXPECT_THROW_WITH(parse_yaml("a: [1, 2\nb: 3\n", "bad.yaml"), ConfigError,
                            "bad.yaml:", "YAML syntax error");
}

TEST_F(ConfigIoTest, DuplicateKeysAreErrors) {
  FLUXVLA_EXPECT_THROW_WITH(parse_yaml("a: 1\nb: 2\na: 3\n", "dup.yaml"), ConfigError, "dup.yaml:3",
                            "duplicate key 'a'");
}

TEST_F(ConfigIoTest, MissingFileIsIoError) {
  FLUXVLA_EXPECT_THROW_WITH(load_yaml_file("/nonexistent/x.yaml"), IoError, "/nonexistent/x.yaml");
}

TEST_F(ConfigIoTest, DumpQuotesAmbiguousStrings) {
  ConfigValue v = ConfigValue::map();
  v.set("s1", ConfigValue::string("true"));
  v.set("s2", ConfigValue::string("224"));
  v.set("s3", ConfigValue::string("a: b"));
  v.set("s4", ConfigValue::string(""));
  v.set("s5", ConfigValue::string("${x}"));
  v.set("f", ConfigValue::floating(1.0));
  const std::string text = to_yaml(v);
  EXPECT_NE(text.find("s1: \"true\""), std::string::npos) << text;
  EXPECT_NE(text.find("s2: \"224\""), std::string::npos) << text;
  EXPECT_NE(text.find("f: 1.0"), std::string::npos) << text;
  EXPECT_EQ(parse_yaml(text), v);
}

// Random trees must survive dump -> parse unchanged (block and flow style).
ConfigValue random_tree(Rng* rng, int depth) {
  const int kind = static_cast<int>(rng->uniform_int(0, depth > 0 ? 7 : 4));
  static const std::vector<std::string> kStrings = {"x",  "224",   "true",     "null",      "a: b",
                                                    "#c", "- d",   "e f",      "[g]",       "${h}",
                                                    "",   " lead", "quote\"d", "new\nline", "1e5"};
  switch (kind) {
    case 0: return ConfigValue::null();
    case 1: return ConfigValue::boolean(rng->bernoulli(0.5));
    case 2: return ConfigValue::integer(rng->uniform_int(-1000000, 1000000));
    case 3:
      return ConfigValue::floating(rng->normal() *
                                   std::pow(10.0, static_cast<double>(rng->uniform_int(-8, 8))));
    case 4: return ConfigValue::string(kStrings[rng->uniform_int(0, kStrings.size() - 1)]);
    case 5:
    case 6: {
      ConfigValue m = ConfigValue::map();
      const int n = static_cast<int>(rng->uniform_int(0, 4));
      for (int i = 0; i < n; ++i)
        m.set(kStrings[rng->uniform_int(0, kStrings.size() - 1)] + std::to_string(i),
              random_tree(rng, depth - 1));
      return m;
    }
    default: {
      ConfigValue::List items;
      const int n = static_cast<int>(rng->uniform_int(0, 4));
      for (int i = 0; i < n; ++i) items.push_back(random_tree(rng, depth - 1));
      return ConfigValue::list(items);
    }
  }
}

TEST_F(ConfigIoTest, RandomTreesRoundTrip) {
  FLUXVLA_TEST_SEED_SCOPE(seed, 20261212);
  Rng rng(seed);
  for (int trial = 0; trial < testing::test_repeat(500); ++trial) {
    ConfigValue tree = ConfigValue::map();
    tree.set("root", random_tree(&rng, 4));
    const std::string block = to_yaml(tree);
    ASSERT_EQ(parse_yaml(block), tree) << "trial " << trial << "\n" << block;
    const std::string flow = to_flow_yaml(tree);
    ASSERT_EQ(parse_yaml(flow), tree) << "seed " << seed << " trial " << trial << "\n" << flow;
  }
}

TEST_F(ConfigIoTest, JsonKeepsOrderAndTypes) {
  const ConfigValue v = parse_yaml("b: 1\na: [1.5, x, true, null]\n");
  EXPECT_EQ(to_json(v).dump(), R"({"b":1,"a":[1.5,"x",true,null]})");
}

}  // namespace
}  // namespace fluxvla
