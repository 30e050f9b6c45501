#include "fluxvla/runtime/postprocess/post_process_options.h"

#include <gtest/gtest.h>

#include "fluxvla/core/config_io.h"
#include "fluxvla/core/rng.h"
#include "fluxvla/runtime/postprocess/jerk_filter.h"
#include "fluxvla/runtime/postprocess/joint_mpc.h"
#include "test_support.h"
#include "test_util.h"

namespace fluxvla::postprocess {
namespace {

using testing::build;
using testing::random_reference;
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

// The documented defaults (docs/registry.md), written out independently of Options{}: changing a
// default must be a deliberate edit here and in the docs, not a side effect.
const char* kCommonDefaults =
    "mode: tracking, joint_indices: [], stitch_steps: 0, max_velocity: [5.0], max_acceleration: [20.0], "
    "max_jerk: [20.0], fallback: clamped_reference, num_threads: 1, limit_tolerance: 1.0e-06";
const char* kJointMpcDefaults =
    "tracking_weight: 3.0, regularization: 0.0001, terminal_weight: null, stop_weight: null, period_s: null, "
    "max_iterations: 50, tolerance: 1.0e-09, viable_terminal_state: true, warm_start: false";
const char* kJerkLimitedFilterDefaults = "settle_steps: 15";

ConfigValue effective_options(const PostProcessor& p) {
  if (const auto* mpc = dynamic_cast<const JointMpc*>(&p)) return dump_options(mpc->options());
  if (const auto* filter = dynamic_cast<const JerkLimitedFilter*>(&p)) return dump_options(filter->options());
  ADD_FAILURE() << "unknown post-processor type";
  return ConfigValue::map();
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
}

TEST_P(PostProcessOptionsTest, DocumentedDefaultsAreTheOnesUsed) {
  const std::string type = GetParam();
  const ConfigValue documented = parse_yaml(fmt::format(
      "{{{}, {}}}", kCommonDefaults, type == "JointMpc" ? kJointMpcDefaults : kJerkLimitedFilterDefaults));
  // 1. What the registry documents (`fluxvla registry`, docs/registry.md) is the list above.
  for (const auto& o : test_registry().type(PostProcessor::kRegistryCategory, type).options) {
    const ConfigValue* want = documented.find(o.name);
    ASSERT_NE(want, nullptr) << "option '" << o.name << "' is not in the documented list of this test";
    EXPECT_EQ(o.default_value, *want) << o.name << ": registry documents " << o.default_value.describe();
  }
  EXPECT_EQ(test_registry().type(PostProcessor::kRegistryCategory, type).options.size(), documented.size());
  // 2. The processor built from `{type: X}` holds exactly those values.
  const auto from_defaults = build(block(""), 12, 3);
  EXPECT_EQ(effective_options(*from_defaults), documented);
  // 3. And it behaves like one built with every documented value spelled out: no default hides in
  //    the construction path. The reference jumps, so the limits are active.
  ConfigValue spelled = documented;
  spelled.set("type", ConfigValue::string(type));
  auto explicit_values = test_registry().build<PostProcessor>(spelled, "pp", TrajectoryLayout{12, 3});
  FLUXVLA_TEST_SEED_SCOPE(seed, 31);
  Rng rng(seed);
  const Trajectory reference = random_reference(&rng, 12, 3, 0.0, 0.05, 2.0);
  Trajectory out_a = Trajectory::zeros(12, 3, 0, 0.05, true), out_b = out_a;
  const PostProcessReport report_a = from_defaults->process(reference, &out_a);
  explicit_values->process(reference, &out_b);
  EXPECT_EQ(out_a.positions, out_b.positions);
  EXPECT_NE(out_a.positions, reference.positions) << "the limits should have changed this reference";
  EXPECT_TRUE(report_a.ok());
  // 4. A solver setting reaches the solver: one interior-point iteration cannot converge.
  if (type == "JointMpc") {
    const auto starved = build(block("max_iterations: 1"), 12, 3);
    Trajectory out_c = out_a;
    EXPECT_EQ(starved->process(reference, &out_c).num_fallbacks, 3);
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
