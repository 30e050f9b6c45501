#include "fluxvla/runtime/postprocess/postprocess.h"

#include <gtest/gtest.h>

#include "fluxvla/runtime/postprocess/post_processor.h"
#include "fluxvla/runtime/runtime.h"
#include "test_support.h"

namespace fluxvla::postprocess {
namespace {

class RegisterPostprocessTest : public fluxvla::testing::FluxvlaTest {};

TEST_F(RegisterPostprocessTest, DeclaresTheCategoryWithBothBackends) {
  Registry registry;
  register_runtime(registry);
  const CategoryInfo& info = registry.category(PostProcessor::kRegistryCategory);
  EXPECT_TRUE(info.declared);
  EXPECT_EQ(info.owner, "runtime");
  EXPECT_EQ(info.types, (std::vector<std::string>{"JerkLimitedFilter", "JointMpc"}));
  FLUXVLA_EXPECT_THROW_WITH(registry.type(PostProcessor::kRegistryCategory, "Ruckig"), ConfigError,
                            "JointMpc");
}

}  // namespace
}  // namespace fluxvla::postprocess
