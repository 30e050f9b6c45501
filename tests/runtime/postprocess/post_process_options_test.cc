#include "fluxvla/runtime/postprocess/post_process_options.h"

#include <gtest/gtest.h>

#include "fluxvla/core/config_io.h"
#include "test_support.h"
#include "test_util.h"

namespace fluxvla::postprocess {
namespace {

using testing::build;
using testing::test_registry;

class PostProcessOptionsTest : public fluxvla::testing::FluxvlaTest,
                               public ::testing::WithParamInterface<const char*> {
 protected:
  std::string block(const std::string& extra) const {
    return fmt::format("{{type: {}{}{}}}", GetParam(), extra.empty() ? "" : ", ", extra);
  }
};

TEST_P(PostProcessOptionsTest, InvalidConfigsFailAtConstructionNamingThePath) {
  FLUXVLA_EXPECT_THROW_WITH(build(block("max_jerk: [1, 2, 3, -1]"), 10, 4), ConfigError,
                            "inference.postprocess.max_jerk[3] = -1: must be > 0");
  FLUXVLA_EXPECT_THROW_WITH(build(block("max_velocity: [0.0]"), 10, 4), ConfigError,
                            "inference.postprocess.max_velocity[0] = 0: must be > 0");
  FLUXVLA_EXPECT_THROW_WITH(build(block("max_acceleration: [.nan]"), 10, 4), ConfigError,
                            "inference.postprocess.max_acceleration[0] = nan");
  FLUXVLA_EXPECT_THROW_WITH(build(block("max_jerk: []"), 10, 4), ConfigError,
                            "inference.postprocess.max_jerk");
  FLUXVLA_EXPECT_THROW_WITH(build(block("joint_indices: [0, 1, 14]"), 10, 14), ConfigError,
                            "inference.postprocess.joint_indices[2] = 14: out of range for action_dim 14");
  FLUXVLA_EXPECT_THROW_WITH(build(block("joint_indices: [0, -1]"), 10, 4), ConfigError,
                            "inference.postprocess.joint_indices[1] = -1: must be >= 0");
  FLUXVLA_EXPECT_THROW_WITH(build(block("joint_indices: [2, 2]"), 10, 4), ConfigError,
                            "inference.postprocess.joint_indices[1] = 2: listed twice");
  FLUXVLA_EXPECT_THROW_WITH(build(block("stitch_steps: 10"), 10, 4), ConfigError,
                            "inference.postprocess.stitch_steps = 10: must be < horizon 10");
  FLUXVLA_EXPECT_THROW_WITH(build(block("stitch_steps: -1"), 10, 4), ConfigError,
                            "inference.postprocess.stitch_steps = -1: must be >= 0");
  FLUXVLA_EXPECT_THROW_WITH(build(block("joint_indices: [0, 1], max_jerk: [1, 2, 3]"), 10, 4), ConfigError,
                            "inference.postprocess.max_jerk: has 3 values; expected 1 (all joints) or 2");
  FLUXVLA_EXPECT_THROW_WITH(build(block("num_threads: 0"), 10, 4), ConfigError,
                            "inference.postprocess.num_threads");
  FLUXVLA_EXPECT_THROW_WITH(build(block("mode: fast"), 10, 4), ConfigError, "inference.postprocess.mode",
                            "tracking", "settle");
  FLUXVLA_EXPECT_THROW_WITH(build(block("max_jerks: [1]"), 10, 4), ConfigError, "unknown option 'max_jerks'",
                            "did you mean 'max_jerk'");
  FLUXVLA_EXPECT_THROW_WITH(build(block("max_jerk: \"20\""), 10, 4), ConfigError,
                            "inference.postprocess.max_jerk");
  FLUXVLA_EXPECT_THROW_WITH(build(block(""), 1, 4), ConfigError, "horizon 1");
}

TEST_P(PostProcessOptionsTest, DefaultsConstructAndRoundTrip) {
  // Every registered type constructs from its defaults; the resolved config (defaults filled in)
  // round-trips through YAML and rebuilds an identical processor.
  const ConfigValue resolved =
      test_registry().resolve(PostProcessor::kRegistryCategory, parse_yaml(block("")), "pp");
  const ConfigValue reparsed = parse_yaml(to_yaml(resolved));
  EXPECT_EQ(reparsed, resolved);
  EXPECT_EQ(test_registry().resolve(PostProcessor::kRegistryCategory, reparsed, "pp"), resolved);
  auto a = test_registry().build<PostProcessor>(resolved, "pp", TrajectoryLayout{10, 3});
  ASSERT_NE(a, nullptr);
  EXPECT_EQ(a->layout().horizon, 10);
  // Documented defaults are the ones used.
  for (const auto& o : test_registry().type(PostProcessor::kRegistryCategory, GetParam()).options) {
    const ConfigValue* v = resolved.find(o.name);
    ASSERT_NE(v, nullptr) << o.name;
    EXPECT_EQ(*v, o.default_value) << o.name;
  }
}

INSTANTIATE_TEST_SUITE_P(Backends, PostProcessOptionsTest,
                         ::testing::Values("JointMpc", "JerkLimitedFilter"));

TEST(CommonPostProcessOptions, ChannelsAndLimits) {
  CommonPostProcessOptions o;
  EXPECT_EQ(o.channels(3), (std::vector<int64_t>{0, 1, 2}));
  o.joint_indices = {4, 1};
  o.max_velocity = {1.0, 2.0};
  EXPECT_EQ(o.channels(6), (std::vector<int64_t>{4, 1}));
  EXPECT_EQ(o.limits(1).max_velocity, 2.0);
  EXPECT_EQ(o.limits(1).max_jerk, 20.0);
}

}  // namespace
}  // namespace fluxvla::postprocess
