#include "fluxvla/core/options.h"

#include "fluxvla/core/config_io.h"
#include "test_support.h"

namespace fluxvla {
namespace {

enum class Interp { kBilinear, kArea };

}  // namespace

template <>
struct EnumTraits<Interp> {
  static std::vector<std::pair<Interp, std::string_view>> names() {
    return {{Interp::kBilinear, "bilinear"}, {Interp::kArea, "area"}};
  }
};

namespace {

struct ExampleOptions {
  std::array<int64_t, 2> size = {224, 224};
  Interp interpolation = Interp::kBilinear;
  double scale = 1.0;
  int32_t count = 3;
  size_t workers = 2;
  bool enabled = true;
  std::string name = "resize";
  std::vector<float> mean = {0.5f, 0.5f, 0.5f};
  std::optional<int64_t> limit;
  std::map<std::string, double> weights;
  ConfigValue extra;
  std::string path;

  template <class V>
  void visit(V& v) {
    v.field("size", &size, "Output [height, width] in pixels.");
    v.field("interpolation", &interpolation, "Resampling filter.");
    v.field("scale", &scale, "Scale factor.");
    v.field("count", &count, "A 32-bit count.");
    v.field("workers", &workers, "Worker threads.");
    v.field("enabled", &enabled, "Whether to run.");
    v.field("name", &name, "Display name.");
    v.field("mean", &mean, "Per-channel mean.");
    v.field("limit", &limit, "Optional limit.");
    v.field("weights", &weights, "Named weights.");
    v.field("extra", &extra, "Passed through.");
    v.required("path", &path, "Where things are.");
  }

  void validate() const {
    if (scale <= 0) throw ConfigError(fmt::format("scale = {}: must be > 0", scale));
    for (size_t i = 0; i < mean.size(); ++i) {
      if (mean[i] < 0) throw ConfigError(fmt::format("mean[{}] = {}: must be >= 0", i, mean[i]));
    }
  }
};

class OptionsTest : public testing::FluxvlaTest {
 protected:
  ExampleOptions parse(const std::string& text) {
    return parse_options<ExampleOptions>(parse_yaml(text, "t.yaml"), "data.transforms[3]", ParseContext{});
  }
};

TEST_F(OptionsTest, DefaultsFillMissingFields) {
  const ExampleOptions o = parse("path: /data\n");
  EXPECT_EQ(o.size, (std::array<int64_t, 2>{224, 224}));
  EXPECT_EQ(o.path, "/data");
  EXPECT_FALSE(o.limit.has_value());
}

TEST_F(OptionsTest, ParsesEveryFieldType) {
  const ExampleOptions o = parse(
      "path: p\nsize: [96, 128]\ninterpolation: area\nscale: 2\ncount: -4\nworkers: 8\nenabled: false\nname: "
      "n\n"
      "mean: [0.1, 0.2]\nlimit: 7\nweights: {a: 1.5}\nextra: {anything: [1]}\n");
  EXPECT_EQ(o.size, (std::array<int64_t, 2>{96, 128}));
  EXPECT_EQ(o.interpolation, Interp::kArea);
  EXPECT_DOUBLE_EQ(o.scale, 2.0);  // int accepted for float
  EXPECT_EQ(o.count, -4);
  EXPECT_EQ(o.workers, 8u);
  EXPECT_FALSE(o.enabled);
  EXPECT_EQ(o.mean, (std::vector<float>{0.1f, 0.2f}));
  EXPECT_EQ(o.limit, 7);
  EXPECT_DOUBLE_EQ(o.weights.at("a"), 1.5);
  EXPECT_EQ(o.extra, parse_yaml("anything: [1]"));
}

TEST_F(OptionsTest, WrongTypeNamesPathExpectedTypeAndOrigin) {
  FLUXVLA_EXPECT_THROW_WITH(parse("path: p\nsize: \"224\"\n"), ConfigError,
                            "data.transforms[3].size: expected [int, int], got \"224\"", "t.yaml:2");
  FLUXVLA_EXPECT_THROW_WITH(parse("path: p\nsize: [1, 2, 3]\n"), ConfigError, "size: expected [int, int]",
                            "has 3 elements");
  FLUXVLA_EXPECT_THROW_WITH(parse("path: p\nsize: [1, 2.5]\n"), ConfigError,
                            "size: expected [int, int], got [1, 2.5]");
  FLUXVLA_EXPECT_THROW_WITH(parse("path: p\ninterpolation: cubic\n"), ConfigError,
                            "interpolation: expected one of {bilinear, area}, got \"cubic\"");
  FLUXVLA_EXPECT_THROW_WITH(parse("path: p\ncount: 1.5\n"), ConfigError, "count: expected int, got 1.5");
  FLUXVLA_EXPECT_THROW_WITH(parse("path: p\ncount: 3000000000\n"), ConfigError, "count", "out of range");
  FLUXVLA_EXPECT_THROW_WITH(parse("path: p\nworkers: -1\n"), ConfigError, "workers", "must be >= 0");
  FLUXVLA_EXPECT_THROW_WITH(parse("path: p\nenabled: 1\n"), ConfigError, "enabled: expected bool, got 1");
  FLUXVLA_EXPECT_THROW_WITH(parse("path: p\nmean: [0.1, x]\n"), ConfigError,
                            "mean[1]: expected float, got \"x\"");
  FLUXVLA_EXPECT_THROW_WITH(parse("path: p\nweights: {a: x}\n"), ConfigError, "weights.a: expected float");
  FLUXVLA_EXPECT_THROW_WITH(parse("path: p\nname: [1]\n"), ConfigError, "name: expected string, got [1]");
  FLUXVLA_EXPECT_THROW_WITH(parse("path: p\nlimit: x\n"), ConfigError, "limit: expected int");
}

TEST_F(OptionsTest, UnknownKeySuggestsTheClosestOption) {
  FLUXVLA_EXPECT_THROW_WITH(parse("path: p\nszie: [1, 2]\n"), ConfigError, "data.transforms[3].szie",
                            "unknown option 'szie'", "did you mean 'size'?", "valid options:", "t.yaml:2");
  FLUXVLA_EXPECT_THROW_WITH(parse("path: p\ncompletely_different: 1\n"), ConfigError, "unknown option");
}

TEST_F(OptionsTest, MissingRequiredOptionIsNamed) {
  FLUXVLA_EXPECT_THROW_WITH(parse("size: [1, 2]\n"), ConfigError, "data.transforms[3].path",
                            "required option");
}

TEST_F(OptionsTest, ValidateErrorsArePrefixedWithThePath) {
  FLUXVLA_EXPECT_THROW_WITH(parse("path: p\nscale: -1\n"), ConfigError,
                            "data.transforms[3].scale = -1: must be > 0");
  FLUXVLA_EXPECT_THROW_WITH(parse("path: p\nmean: [1, -2]\n"), ConfigError,
                            "data.transforms[3].mean[1] = -2");
}

TEST_F(OptionsTest, NonMapConfigIsRejected) {
  FLUXVLA_EXPECT_THROW_WITH(parse("[1, 2]"), ConfigError, "data.transforms[3]", "expected a map of options");
}

TEST_F(OptionsTest, DumpWritesEveryFieldAndRoundTrips) {
  const ExampleOptions o = parse("path: p\nsize: [96, 96]\nlimit: 3\n");
  const ConfigValue dumped = dump_options(o);
  EXPECT_EQ(dumped.keys().size(), 12u);
  EXPECT_EQ(*dumped.find("interpolation"), ConfigValue::string("bilinear"));
  const ExampleOptions again = parse_options<ExampleOptions>(dumped, "x", ParseContext{});
  EXPECT_EQ(dump_options(again), dumped);
  // Through YAML text too.
  EXPECT_EQ(parse_yaml(to_yaml(dumped)), dumped);
}

TEST_F(OptionsTest, DescribedDefaultsEqualTheDefaultsUsed) {
  const auto specs = describe_options<ExampleOptions>();
  ASSERT_EQ(specs.size(), 12u);
  const ConfigValue used = dump_options(parse("path: p\n"));
  for (const auto& spec : specs) {
    if (spec.required) {
      EXPECT_EQ(spec.name, "path");
      continue;
    }
    EXPECT_EQ(spec.default_value, *used.find(spec.name)) << spec.name;
  }
  EXPECT_EQ(specs[0].type.to_string(), "[int, int]");
  EXPECT_EQ(specs[1].type.to_string(), "one of {bilinear, area}");
  EXPECT_EQ(specs[7].type.to_string(), "list[float]");
  EXPECT_EQ(specs[8].type.to_string(), "optional[int]");
  EXPECT_EQ(specs[9].type.to_string(), "map[string, float]");
  EXPECT_EQ(specs[10].type.to_string(), "any");
}

TEST_F(OptionsTest, ClosestMatch) {
  EXPECT_EQ(closest_match("lenght", {"length", "width"}), "length");
  EXPECT_EQ(closest_match("zzzzzz", {"length", "width"}), std::nullopt);
  EXPECT_EQ(closest_match("Pi0", {"pi0", "PI05"}), "pi0");
}

}  // namespace
}  // namespace fluxvla
