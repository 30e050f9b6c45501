#include "fluxvla/core/text.h"

#include "test_support.h"

namespace fluxvla {
namespace {

class TextTest : public testing::FluxvlaTest {};

TEST_F(TextTest, EditDistance) {
  EXPECT_EQ(edit_distance("kitten", "sitting"), 3u);
  EXPECT_EQ(edit_distance("", "abc"), 3u);
  EXPECT_EQ(edit_distance("ABC", "abc"), 0u);  // case-insensitive
}

TEST_F(TextTest, ClosestMatchOnlySuggestsPlausibleTypos) {
  EXPECT_EQ(closest_match("max_stpes", {"max_steps", "max_epochs"}), "max_steps");
  EXPECT_EQ(closest_match("lr", {"learning_rate"}), std::nullopt);
  EXPECT_EQ(closest_match("x", {}), std::nullopt);
}

TEST_F(TextTest, Join) {
  EXPECT_EQ(join({"a", "b", "c"}), "a, b, c");
  EXPECT_EQ(join({}, "/"), "");
}

}  // namespace
}  // namespace fluxvla
