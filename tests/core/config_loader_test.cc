#include "fluxvla/core/config_loader.h"

#include "fluxvla/core/config_io.h"
#include "test_support.h"

namespace fluxvla {
namespace {

class ConfigLoaderTest : public testing::FluxvlaTest {
 protected:
  std::string write(const std::string& name, const std::string& text) {
    return dir_.write(name, text).string();
  }
  testing::TempDir dir_;
};

ConfigValue yaml(const std::string& text) { return parse_yaml(text); }

TEST_F(ConfigLoaderTest, MultiLevelInheritanceMergesDictsAndReplacesLists) {
  write("_base_/runtime.yaml", "train:\n  seed: 1\n  max_steps: 10\n  tags: [a, b]\n");
  write("_base_/model.yaml",
        "_base_: runtime.yaml\nmodel:\n  width: 256\n  depth: 4\ntrain:\n  max_steps: 20\n");
  const std::string top =
      write("exp.yaml", "_base_: [_base_/model.yaml]\nmodel:\n  depth: 8\ntrain:\n  tags: [c]\n");
  const ConfigValue cfg = load_config(top);
  EXPECT_EQ(cfg, yaml("train:\n  seed: 1\n  max_steps: 20\n  tags: [c]\nmodel:\n  width: 256\n  depth: 8\n"));
  EXPECT_FALSE(cfg.contains("_base_"));
}

TEST_F(ConfigLoaderTest, LaterBasesOverrideEarlierOnes) {
  write("a.yaml", "x: 1\ny: 1\n");
  write("b.yaml", "y: 2\nz: 2\n");
  const ConfigValue cfg = load_config(write("top.yaml", "_base_: [a.yaml, b.yaml]\nz: 3\n"));
  EXPECT_EQ(cfg, yaml("x: 1\ny: 2\nz: 3\n"));
}

TEST_F(ConfigLoaderTest, DiamondInheritanceLoadsTheSharedBaseTwiceWithoutError) {
  write("root.yaml", "shared:\n  a: 1\n  b: 1\n");
  write("left.yaml", "_base_: root.yaml\nshared:\n  a: 2\nleft: true\n");
  write("right.yaml", "_base_: root.yaml\nright: true\n");
  const ConfigValue cfg = load_config(write("top.yaml", "_base_: [left.yaml, right.yaml]\n"));
  // right.yaml re-merges root's `shared.a: 1` after left's 2: later bases win, consistently.
  EXPECT_EQ(cfg, yaml("shared:\n  a: 1\n  b: 1\nleft: true\nright: true\n"));
}

TEST_F(ConfigLoaderTest, InheritanceCycleNamesTheChain) {
  write("a.yaml", "_base_: b.yaml\n");
  write("b.yaml", "_base_: c.yaml\n");
  write("c.yaml", "_base_: a.yaml\n");
  FLUXVLA_EXPECT_THROW_WITH(load_config((dir_.path() / "a.yaml").string()), ConfigError, "inheritance cycle",
                            "a.yaml -> ", "b.yaml -> ", "c.yaml -> ");
  write("self.yaml", "_base_: self.yaml\n");
  FLUXVLA_EXPECT_THROW_WITH(load_config((dir_.path() / "self.yaml").string()), ConfigError, "cycle",
                            "self.yaml");
}

TEST_F(ConfigLoaderTest, MissingBaseNamesBothFiles) {
  const std::string top = write("top.yaml", "_base_: [nope.yaml]\n");
  FLUXVLA_EXPECT_THROW_WITH(load_config(top), ConfigError, "nope.yaml", "not found", "top.yaml");
}

TEST_F(ConfigLoaderTest, BadBaseValuesAreErrors) {
  FLUXVLA_EXPECT_THROW_WITH(load_config(write("t1.yaml", "_base_: 3\n")), ConfigError, "t1.yaml:1", "_base_");
  FLUXVLA_EXPECT_THROW_WITH(load_config(write("t2.yaml", "_base_: [a.yaml, 3]\n")), ConfigError, "_base_[1]",
                            "t2.yaml");
  FLUXVLA_EXPECT_THROW_WITH(load_config(write("t3.yaml", "- 1\n- 2\n")), ConfigError, "t3.yaml",
                            "must be a map");
}

TEST_F(ConfigLoaderTest, DeleteReplacesInsteadOfMerging) {
  write("base.yaml", "optimizer:\n  type: AdamW\n  lr: 0.001\n  betas: [0.9, 0.95]\n");
  const ConfigValue cfg = load_config(
      write("top.yaml", "_base_: base.yaml\noptimizer:\n  _delete_: true\n  type: SGD\n  lr: 0.1\n"));
  EXPECT_EQ(cfg, yaml("optimizer:\n  type: SGD\n  lr: 0.1\n"));
}

TEST_F(ConfigLoaderTest, DeleteFalseMergesAndIsStripped) {
  ConfigValue base = yaml("a:\n  x: 1\n");
  merge_config(&base, yaml("a:\n  _delete_: false\n  y: 2\nb:\n  _delete_: true\n  z: 3\n"));
  EXPECT_EQ(base, yaml("a:\n  x: 1\n  y: 2\nb:\n  z: 3\n"));
}

TEST_F(ConfigLoaderTest, DeleteMustBeBool) {
  ConfigValue base = yaml("a:\n  x: 1\n");
  FLUXVLA_EXPECT_THROW_WITH(merge_config(&base, yaml("a:\n  _delete_: yes\n")), ConfigError, "a._delete_",
                            "true or false");
}

TEST_F(ConfigLoaderTest, InterpolationWholeValueKeepsType) {
  ConfigValue cfg = yaml(
      "model:\n  dims: [7, 14]\n  head:\n    hidden: 512\ndata:\n  action_dim: ${model.dims[1]}\n  head: "
      "${model.head}\n"
      "  label: \"w=${model.head.hidden}/d=${model.dims}\"\n");
  FLUXVLA_EXPECT_THROW_WITH(interpolate_config(&cfg), ConfigError, "data.label", "must name a scalar",
                            "model.dims");
  cfg = yaml(
      "model:\n  dims: [7, 14]\n  head:\n    hidden: 512\ndata:\n  action_dim: ${model.dims[1]}\n"
      "  head: ${model.head}\n  label: \"w=${model.head.hidden}-${model.dims[0]}\"\n");
  interpolate_config(&cfg);
  EXPECT_EQ(*cfg.find("data"), yaml("action_dim: 14\nhead:\n  hidden: 512\nlabel: w=512-7\n"));
}

TEST_F(ConfigLoaderTest, InterpolationFollowsChainsAndReferencesThroughReferences) {
  ConfigValue cfg = yaml("a: ${b}\nb: ${c}\nc:\n  d: [1, {e: 5}]\nf: ${a.d[1].e}\n");
  interpolate_config(&cfg);
  EXPECT_EQ(*cfg.find("f"), ConfigValue::integer(5));
  EXPECT_EQ(*cfg.find("a"), yaml("d: [1, {e: 5}]"));
}

TEST_F(ConfigLoaderTest, InterpolationMissingReferenceNamesBothEnds) {
  ConfigValue cfg = parse_yaml("model:\n  width: 3\ndata:\n  dim: ${model.widht}\n", "exp.yaml");
  FLUXVLA_EXPECT_THROW_WITH(interpolate_config(&cfg), ConfigError, "data.dim", "exp.yaml:4", "${model.widht}",
                            "'model' has no key 'widht'", "width");
  cfg = yaml("a: [1]\nb: ${a[3]}\n");
  FLUXVLA_EXPECT_THROW_WITH(interpolate_config(&cfg), ConfigError, "b", "index [3] out of range", "length 1");
}

TEST_F(ConfigLoaderTest, InterpolationCyclesAreErrors) {
  ConfigValue cfg = yaml("a: ${b}\nb: ${c}\nc: ${a}\n");
  FLUXVLA_EXPECT_THROW_WITH(interpolate_config(&cfg), ConfigError, "interpolation cycle", "a -> b -> c -> a");
  cfg = yaml("a:\n  b: ${a}\n");
  FLUXVLA_EXPECT_THROW_WITH(interpolate_config(&cfg), ConfigError, "interpolation cycle", "a.b");
  cfg = yaml("x: \"${x}-suffix\"\n");
  FLUXVLA_EXPECT_THROW_WITH(interpolate_config(&cfg), ConfigError, "interpolation cycle");
}

TEST_F(ConfigLoaderTest, InterpolationEscapes) {
  ConfigValue cfg = yaml("a: \"$${not.a.ref}\"\nb: ${a}\nc: \"x $${y} ${d}\"\nd: 1\n");
  interpolate_config(&cfg);
  EXPECT_EQ(*cfg.find("a"), ConfigValue::string("${not.a.ref}"));
  EXPECT_EQ(*cfg.find("b"), ConfigValue::string("${not.a.ref}"));
  EXPECT_EQ(*cfg.find("c"), ConfigValue::string("x ${y} 1"));
}

TEST_F(ConfigLoaderTest, UnterminatedReferenceIsAnError) {
  ConfigValue cfg = yaml("a: \"${b\"\n");
  FLUXVLA_EXPECT_THROW_WITH(interpolate_config(&cfg), ConfigError, "a", "unterminated");
}

TEST_F(ConfigLoaderTest, OverridesAreTypedByYaml) {
  ConfigValue cfg = yaml("train:\n  max_steps: 10\n  lr: 0.1\n  name: x\n");
  apply_override(&cfg, "train.max_steps=100");
  apply_override(&cfg, "train.lr=1e-4");
  apply_override(&cfg, "train.name=\"224\"");
  apply_override(&cfg, "train.flag=true");
  apply_override(&cfg, "train.size=[96, 96]");
  apply_override(&cfg, "train.opts={a: 1}");
  apply_override(&cfg, "train.nothing=");
  EXPECT_EQ(cfg,
            yaml("train:\n  max_steps: 100\n  lr: 0.0001\n  name: \"224\"\n  flag: true\n  size: [96, 96]\n"
                 "  opts: {a: 1}\n  nothing: null\n"));
  EXPECT_EQ(cfg.find("train")->find("max_steps")->origin().file, "--set train.max_steps");
}

TEST_F(ConfigLoaderTest, OverridesIndexListsAndCreateKeys) {
  ConfigValue cfg = yaml("data:\n  transforms:\n    - type: A\n    - type: B\n      size: [1, 2]\n");
  apply_override(&cfg, "data.transforms[1].size[0]=224");
  apply_override(&cfg, "data.transforms[0].new_key=5");
  apply_override(&cfg, "brand.new.path=x");
  EXPECT_EQ(
      cfg, yaml("data:\n  transforms:\n    - type: A\n      new_key: 5\n    - type: B\n      size: [224, 2]\n"
                "brand:\n  new:\n    path: x\n"));
}

TEST_F(ConfigLoaderTest, OverrideErrorsNameThePath) {
  ConfigValue cfg = yaml("a:\n  list: [1, 2]\n  n: 3\n");
  FLUXVLA_EXPECT_THROW_WITH(apply_override(&cfg, "a.list[2]=1"), ConfigError, "a.list", "out of range",
                            "length 2");
  FLUXVLA_EXPECT_THROW_WITH(apply_override(&cfg, "a.n.x=1"), ConfigError, "'a.n'", "not a map");
  FLUXVLA_EXPECT_THROW_WITH(apply_override(&cfg, "a[0]=1"), ConfigError, "'a'", "not a list");
  FLUXVLA_EXPECT_THROW_WITH(apply_override(&cfg, "novalue"), ConfigError, "path=value");
  FLUXVLA_EXPECT_THROW_WITH(apply_override(&cfg, "=1"), ConfigError, "path=value");
  FLUXVLA_EXPECT_THROW_WITH(apply_override(&cfg, "a..b=1"), ConfigError, "a..b");
  FLUXVLA_EXPECT_THROW_WITH(apply_override(&cfg, "a.x=[1,"), ConfigError, "--set a.x=[1,", "YAML");
}

TEST_F(ConfigLoaderTest, OverridesApplyBeforeInterpolation) {
  const std::string top = write("e.yaml", "model:\n  width: 3\nhead:\n  width: ${model.width}\n");
  ConfigLoadOptions options;
  options.overrides = {"model.width=8"};
  const ConfigValue cfg = load_config(top, options);
  EXPECT_EQ(*cfg.find("head")->find("width"), ConfigValue::integer(8));
  options.interpolate = false;
  EXPECT_EQ(*load_config(top, options).find("head")->find("width"), ConfigValue::string("${model.width}"));
}

TEST_F(ConfigLoaderTest, ErrorsInBaseFilesNameThatFile) {
  write("base.yaml", "a: [1, 2\n");
  FLUXVLA_EXPECT_THROW_WITH(load_config(write("top.yaml", "_base_: base.yaml\n")), ConfigError,
                            "base.yaml:", "YAML");
}

TEST_F(ConfigLoaderTest, FindPathExplainsMisses) {
  const ConfigValue cfg = yaml("a:\n  b: [1]\n");
  std::string why;
  EXPECT_EQ(find_path(cfg, ConfigPath::parse("a.b[0]"), &why)->as_int(), 1);
  EXPECT_EQ(find_path(cfg, ConfigPath::parse("a.c"), &why), nullptr);
  EXPECT_EQ(why, "'a' has no key 'c'");
}

}  // namespace
}  // namespace fluxvla
