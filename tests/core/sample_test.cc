#include "fluxvla/core/sample.h"

#include "test_support.h"

namespace fluxvla {
namespace {

class SampleTest : public testing::FluxvlaTest {};

Sample make_sample() {
  Sample s;
  s.set("observation.state", Array::zeros(DType::kFloat32, {1, 14}));
  s.set("action", Array::zeros(DType::kFloat32, {50, 14}));
  s.set("task", std::string("pick the cube"));
  s.set("episode_index", int64_t{3});
  s.set("timestamp", 0.5);
  s.set("intervention", false);
  s.set("tasks", std::vector<std::string>{"a", "b"});
  return s;
}

TEST_F(SampleTest, KeepsInsertionOrderAndReplacesInPlace) {
  Sample s = make_sample();
  s.set("action", Array::zeros(DType::kFloat32, {10, 7}));
  EXPECT_EQ(s.keys(), (std::vector<std::string>{"observation.state", "action", "task", "episode_index",
                                                "timestamp", "intervention", "tasks"}));
  EXPECT_EQ(s.array("action").shape(), (Shape{10, 7}));
}

TEST_F(SampleTest, TypedLookups) {
  const Sample s = make_sample();
  EXPECT_EQ(s.string("task"), "pick the cube");
  EXPECT_EQ(s.integer("episode_index"), 3);
  EXPECT_DOUBLE_EQ(s.real("timestamp"), 0.5);
  EXPECT_DOUBLE_EQ(s.real("episode_index"), 3.0);
  EXPECT_FALSE(s.boolean("intervention"));
  EXPECT_EQ(s.strings("tasks").size(), 2u);
}

TEST_F(SampleTest, MissingKeyListsKeysWithHint) {
  const Sample s = make_sample();
  FLUXVLA_EXPECT_THROW_WITH(s.array("observation.states"), InvalidArgument,
                            "sample has no key 'observation.states'", "did you mean 'observation.state'?",
                            "keys: observation.state action task");
  FLUXVLA_EXPECT_THROW_WITH(Sample().get("x"), InvalidArgument, "the sample is empty");
}

TEST_F(SampleTest, WrongKindIsNamed) {
  const Sample s = make_sample();
  FLUXVLA_EXPECT_THROW_WITH(s.array("task"), InvalidArgument, "'task' holds a string, not a array");
  FLUXVLA_EXPECT_THROW_WITH(s.integer("timestamp"), InvalidArgument, "'timestamp' holds a float, not a int");
  FLUXVLA_EXPECT_THROW_WITH(s.real("task"), InvalidArgument, "holds a string");
}

TEST_F(SampleTest, RenameAndErase) {
  Sample s = make_sample();
  s.rename("observation.state", "state");
  EXPECT_EQ(s.keys().front(), "state");
  FLUXVLA_EXPECT_THROW_WITH(s.rename("state", "action"), InvalidArgument, "'action' already exists");
  FLUXVLA_EXPECT_THROW_WITH(s.rename("nope", "x"), InvalidArgument, "no key 'nope'");
  s.erase("task");
  EXPECT_FALSE(s.contains("task"));
  FLUXVLA_EXPECT_THROW_WITH(s.erase("task"), InvalidArgument, "no key 'task'");
  EXPECT_EQ(s.size(), 6u);
}

TEST_F(SampleTest, Describe) {
  const std::string text = make_sample().describe();
  EXPECT_NE(text.find("action: float32[50, 14]"), std::string::npos) << text;
  EXPECT_NE(text.find("task: \"pick the cube\""), std::string::npos) << text;
}

}  // namespace
}  // namespace fluxvla
