#include "fluxvla/core/registry.h"

#include "fluxvla/core/config_io.h"
#include "test_support.h"

namespace fluxvla {
namespace {

// A small two-level hierarchy: a Pipeline owns a list of Steps and one Sink.
struct Step {
  static constexpr std::string_view kRegistryCategory = "Transform";
  using BuildArgs = std::tuple<int>;  // the owner passes a run-time dimension
  virtual ~Step() = default;
  virtual int apply(int x) const = 0;
};

struct AddStep : Step {
  struct Options {
    int amount = 1;
    template <class V>
    void visit(V& v) {
      v.field("amount", &amount, "What to add.");
    }
    void validate() const {
      if (amount == 13) throw ConfigError("amount = 13: unlucky");
    }
  };
  AddStep(Options o, int dim) : options(o), dim_(dim) {}
  int apply(int x) const override { return x + options.amount * dim_; }
  Options options;
  int dim_;
};

struct ScaleStep : Step {
  struct Options {
    int factor = 2;
    template <class V>
    void visit(V& v) {
      v.required("factor", &factor, "Multiplier.");
    }
  };
  ScaleStep(Options o, const BuildContext& ctx, int) : options(o), path(ctx.path) {}
  int apply(int x) const override { return x * options.factor; }
  Options options;
  std::string path;
};

struct ThrowingStep : Step {
  struct Options {
    template <class V>
    void visit(V&) {}
  };
  ThrowingStep(Options, int) { throw InvalidArgument("dimension not supported"); }
  int apply(int x) const override { return x; }
};

struct Pipeline {
  static constexpr std::string_view kRegistryCategory = "TrainRunner";
  virtual ~Pipeline() = default;
  virtual int run(int x) const = 0;
};

struct ChainPipeline : Pipeline {
  struct Options {
    int dim = 1;
    std::vector<Component<Step>> steps;
    Component<Step> last;
    template <class V>
    void visit(V& v) {
      v.field("dim", &dim, "Dimension handed to each step.");
      v.field("steps", &steps, "Ordered steps.");
      v.field("last", &last, "Final step (optional).");
    }
  };
  ChainPipeline(Options o, const BuildContext& ctx) {
    for (const auto& s : o.steps) steps.push_back(ctx.registry.build(s, o.dim));
    if (o.last.is_set()) steps.push_back(ctx.registry.build(o.last, o.dim));
  }
  int run(int x) const override {
    for (const auto& s : steps) x = s->apply(x);
    return x;
  }
  std::vector<std::unique_ptr<Step>> steps;
};

struct OtherBase {
  static constexpr std::string_view kRegistryCategory = "Transform";
  virtual ~OtherBase() = default;
};

void register_test_module(Registry& r) {
  r.declare_category<Step>("", "tests");
  r.declare_category<Pipeline>();
  r.add<Step, AddStep>("Add", "Adds amount * dim.");
  r.add<Step, ScaleStep>("Scale", "Multiplies.");
  r.add<Step, ThrowingStep>("Throwing", "Always fails to construct.");
  r.add<Pipeline, ChainPipeline>("Chain", "Runs steps in order.");
}

class RegistryTest : public testing::FluxvlaTest {
 protected:
  RegistryTest() { register_test_module(registry_); }
  ConfigValue cfg(const std::string& text) { return parse_yaml(text, "exp.yaml"); }
  Registry registry_;
};

TEST_F(RegistryTest, BuildsNestedComponentsThroughOwners) {
  auto p = registry_.build<Pipeline>(
      cfg("type: Chain\ndim: 10\nsteps:\n  - type: Add\n    amount: 2\n  - type: Scale\n    factor: 3\n"),
      "train");
  EXPECT_EQ(p->run(1), (1 + 20) * 3);
  auto* scale = dynamic_cast<ScaleStep*>(dynamic_cast<ChainPipeline*>(p.get())->steps[1].get());
  ASSERT_NE(scale, nullptr);
  EXPECT_EQ(scale->path, "train.steps[1]");
}

TEST_F(RegistryTest, ResolveFillsDefaultsRecursivelyAndRebuildsTheSameObject) {
  const ConfigValue resolved = registry_.resolve(
      "TrainRunner", cfg("type: Chain\nsteps:\n  - type: Add\n  - {type: Scale, factor: 5}\n"), "train");
  EXPECT_EQ(
      resolved,
      parse_yaml("type: Chain\ndim: 1\nsteps:\n  - {type: Add, amount: 1}\n  - {type: Scale, factor: 5}\n"
                 "last: null\n"));
  // Resolving a resolved block is the identity, and it builds the same behaviour.
  EXPECT_EQ(registry_.resolve("TrainRunner", resolved, "train"), resolved);
  EXPECT_EQ(registry_.build<Pipeline>(resolved, "train")->run(4), (4 + 1) * 5);
}

TEST_F(RegistryTest, UnknownTypeListsRegisteredTypesWithHint) {
  FLUXVLA_EXPECT_THROW_WITH(registry_.build<Pipeline>(cfg("type: Chain\nsteps:\n  - type: Scal\n"), "train"),
                            ConfigError, "train.steps[0].type", "unknown Transform type 'Scal'",
                            "did you mean 'Scale'?", "registered Transform types: Add, Scale, Throwing",
                            "exp.yaml:3");
}

TEST_F(RegistryTest, MissingTypeIsNamed) {
  FLUXVLA_EXPECT_THROW_WITH(registry_.build<Pipeline>(cfg("type: Chain\nsteps:\n  - amount: 1\n"), "train"),
                            ConfigError, "train.steps[0]: missing `type` for a Transform", "Add, Scale");
  FLUXVLA_EXPECT_THROW_WITH(registry_.build<Pipeline>(cfg("type: 5\n"), "train"), ConfigError, "train.type",
                            "expected a type name string");
  FLUXVLA_EXPECT_THROW_WITH(registry_.build<Pipeline>(cfg("type: Chain\nsteps: [3]\n"), "train"), ConfigError,
                            "train.steps[0]: expected a Transform block");
}

TEST_F(RegistryTest, UnknownOptionInNestedComponent) {
  FLUXVLA_EXPECT_THROW_WITH(
      registry_.build<Pipeline>(cfg("type: Chain\nsteps:\n  - type: Add\n    amout: 2\n"), "train"),
      ConfigError, "train.steps[0].amout", "did you mean 'amount'?", "exp.yaml:4");
}

TEST_F(RegistryTest, WrongTypeAndMissingRequiredInNestedComponent) {
  FLUXVLA_EXPECT_THROW_WITH(
      registry_.build<Pipeline>(cfg("type: Chain\nsteps:\n  - type: Add\n    amount: \"2\"\n"), "train"),
      ConfigError, "train.steps[0].amount: expected int, got \"2\"");
  FLUXVLA_EXPECT_THROW_WITH(registry_.build<Pipeline>(cfg("type: Chain\nsteps:\n  - type: Scale\n"), "train"),
                            ConfigError, "train.steps[0].factor: required option is missing");
  FLUXVLA_EXPECT_THROW_WITH(registry_.build<Pipeline>(cfg("type: Chain\nsteps: {type: Add}\n"), "train"),
                            ConfigError, "train.steps: expected list[Transform]");
}

TEST_F(RegistryTest, ValidationErrorsNameTheNestedPath) {
  FLUXVLA_EXPECT_THROW_WITH(
      registry_.build<Pipeline>(cfg("type: Chain\nsteps:\n  - type: Add\n    amount: 13\n"), "train"),
      ConfigError, "train.steps[0].amount = 13: unlucky");
}

TEST_F(RegistryTest, ConstructorErrorsGetTheComponentPathAsContext) {
  FLUXVLA_EXPECT_THROW_WITH(registry_.build<Pipeline>(cfg("type: Chain\nlast: {type: Throwing}\n"), "train"),
                            InvalidArgument, "building train (Chain)", "building train.last (Throwing)",
                            "dimension not supported");
}

TEST_F(RegistryTest, UnsetComponentBuildIsAnError) {
  Component<Step> unset;
  unset.path = "train.last";
  FLUXVLA_EXPECT_THROW_WITH(registry_.build(unset, 1), ConfigError, "train.last", "no Transform configured");
}

TEST_F(RegistryTest, CategoryAndTypeLookups) {
  FLUXVLA_EXPECT_THROW_WITH(registry_.category("Transfrom"), ConfigError,
                            "unknown registry category 'Transfrom'", "did you mean 'Transform'?");
  FLUXVLA_EXPECT_THROW_WITH(registry_.type("Head", "DiT"), ConfigError, "unknown Head type 'DiT'",
                            "no Head types are registered");
  const TypeInfo& add = registry_.type("Transform", "Add");
  ASSERT_EQ(add.options.size(), 1u);
  EXPECT_EQ(add.options[0].name, "amount");
  EXPECT_EQ(add.options[0].default_value, ConfigValue::integer(1));
  EXPECT_EQ(add.options[0].doc, "What to add.");
  const TypeInfo& scale = registry_.type("Transform", "Scale");
  EXPECT_TRUE(scale.options[0].required);
  EXPECT_EQ(registry_.type("TrainRunner", "Chain").options[1].type.to_string(), "list[Transform]");
  const CategoryInfo& transform = registry_.category("Transform");
  EXPECT_TRUE(transform.declared);
  EXPECT_EQ(transform.owner, "tests");
  EXPECT_EQ(transform.types, (std::vector<std::string>{"Add", "Scale", "Throwing"}));
  EXPECT_FALSE(registry_.category("Head").declared);
}

TEST_F(RegistryTest, StandardCategoriesExistBeforeAnyRegistration) {
  Registry empty;
  std::vector<std::string> names;
  for (const auto& c : empty.categories()) names.push_back(c.name);
  for (const char* expected :
       {"Collator", "Dataset", "Evaluator", "Head", "InferenceRunner", "LanguageBackbone", "Operator",
        "Optimizer", "PostProcessor", "Projector", "Scheduler", "Task", "Tokenizer", "TrainRunner",
        "Transform", "VLA", "VLM", "VisionBackbone"}) {
    EXPECT_NE(std::find(names.begin(), names.end(), expected), names.end()) << expected;
  }
  EXPECT_TRUE(std::is_sorted(names.begin(), names.end()));
}

TEST_F(RegistryTest, RegistrationMistakesAreErrors) {
  FLUXVLA_EXPECT_THROW_WITH((registry_.add<Step, AddStep>("Add", "again")), Error, "already registered");
  FLUXVLA_EXPECT_THROW_WITH(registry_.declare_category<OtherBase>(), Error, "another base class");
  Registry fresh;
  FLUXVLA_EXPECT_THROW_WITH((fresh.add<Step, AddStep>("Add", "")), Error, "not declared");
}

struct Custom {
  static constexpr std::string_view kRegistryCategory = "Custom";
  virtual ~Custom() = default;
};

TEST_F(RegistryTest, NewCategoriesCanBeDeclared) {
  registry_.declare_category<Custom>("A custom category.", "tests");
  EXPECT_EQ(registry_.category("Custom").doc, "A custom category.");
}

// A copy resolves nested components through itself: with the original destroyed (ASan would
// report a use after free if an entry still pointed at it) and a type added to the copy only.
struct NegateStep : Step {
  struct Options {
    template <class V>
    void visit(V&) {}
  };
  NegateStep(Options, int) {}
  int apply(int x) const override { return -x; }
};

TEST_F(RegistryTest, CopiesResolveAndBuildThroughThemselves) {
  auto original = std::make_unique<Registry>();
  register_test_module(*original);
  Registry copy = *original;
  copy.add<Step, NegateStep>("Negate", "Negates (the copy only).");
  original.reset();
  const ConfigValue block = cfg("type: Chain\nsteps:\n  - type: Negate\n  - {type: Add, amount: 3}\n");
  EXPECT_EQ(copy.resolve("TrainRunner", block, "train").find("steps")->as_list()[0].find("type")->as_string(),
            "Negate");
  EXPECT_EQ(copy.build<Pipeline>(block, "train")->run(2), -2 + 3);
  Registry moved = std::move(copy);
  EXPECT_EQ(moved.build<Pipeline>(block, "train")->run(5), -5 + 3);
  // The fixture's registry never saw the copy's type.
  FLUXVLA_EXPECT_THROW_WITH(registry_.resolve("TrainRunner", block, "train"), ConfigError, "Negate");
}

// Every registered type constructs from its defaults (STYLE.md 9), here for the test module.
TEST_F(RegistryTest, EveryTypeResolvesFromDefaults) {
  for (const auto& name : registry_.category("Transform").types) {
    ConfigValue block = ConfigValue::map();
    block.set("type", ConfigValue::string(name));
    for (const auto& o : registry_.type("Transform", name).options) {
      if (o.required) block.set(o.name, ConfigValue::integer(2));
    }
    const ConfigValue resolved = registry_.resolve("Transform", block, "t");
    EXPECT_EQ(parse_yaml(to_yaml(resolved)), resolved) << name;
  }
}

}  // namespace
}  // namespace fluxvla
