// The Env contract: a seed determines the episode (two envs, same seed: bit-identical
// observations and rollouts), seeds differ, bad actions are errors that change nothing, domain
// randomization changes appearance but not placements, and the shipped evaluation initial states
// (configs/sim/eval_states/) are still what reset() produces.
#include <fstream>

#include <nlohmann/json.hpp>

#include "fluxvla/core/error.h"
#include "fluxvla/io/atomic_file_writer.h"
#include "sim_test_util.h"

namespace fluxvla::sim {
namespace {

class EnvTest : public fluxvla::testing::FluxvlaTest {};

std::vector<Sample> rollout(Env* env, uint64_t seed, int steps) {
  env->reset(seed);
  auto expert = env->make_expert({});
  std::vector<Sample> out;
  std::vector<double> a(env->info().action_dim);
  for (int t = 0; t < steps; ++t) {
    Sample obs;
    env->observe(&obs);
    out.push_back(obs);
    if (!expert->act(*env, a.data())) break;
    if (env->step(a).done) break;
  }
  return out;
}

TEST_F(EnvTest, TheSameSeedGivesTheSameEpisodeInAnotherEnv) {
  const auto task = testing::shipped("cube_on_plate");
  EnvOptions o;
  o.image_width = o.image_height = 64;
  auto a = task->make_env(o), b = task->make_env(o);
  const auto ra = rollout(a.get(), 11, 40), rb = rollout(b.get(), 11, 40);
  ASSERT_EQ(ra.size(), rb.size());
  for (size_t t = 0; t < ra.size(); ++t) {
    for (const char* key :
         {"observation.state", "observation.joint_state", "observation.privileged.object_poses",
          "observation.images.agentview", "observation.images.wrist"}) {
      ASSERT_TRUE(ra[t].array(key).equals(rb[t].array(key))) << key << " at step " << t;
    }
    EXPECT_EQ(ra[t].string("task"), rb[t].string("task"));
  }
  const auto rc = rollout(a.get(), 12, 1);
  EXPECT_FALSE(ra[0]
                   .array("observation.privileged.object_poses")
                   .equals(rc[0].array("observation.privileged.object_poses")));
}

TEST_F(EnvTest, BadActionsAreErrorsAndChangeNothing) {
  const auto task = testing::shipped("lift_cube");
  auto env = task->make_env(testing::no_cameras());
  env->reset(0);
  const std::vector<double> before = env->part_poses();
  FLUXVLA_EXPECT_THROW_WITH(env->step(std::vector<double>(6, 0.0)), InvalidArgument, "6 values",
                            "delta_eef interface takes 7");
  std::vector<double> nan(7, 0.0);
  nan[2] = std::nan("");
  FLUXVLA_EXPECT_THROW_WITH(env->step(nan), InvalidArgument, "action[2]", "not finite");
  EXPECT_EQ(env->steps(), 0);
  EXPECT_EQ(env->part_poses(), before);
  // Out-of-range values are clipped (and counted), not errors.
  std::vector<double> big(7, 0.0);
  big[0] = 5;
  env->step(big);
  EXPECT_EQ(env->steps(), 1);
}

TEST_F(EnvTest, DomainRandomizationChangesAppearanceNotPlacement) {
  const auto task = testing::shipped("lift_cube");
  EnvOptions plain = testing::no_cameras(), random = testing::no_cameras();
  random.randomize_colors = true;
  random.light_jitter = 0.3;
  random.camera_jitter = 0.02;
  random.mass_jitter = 0.3;
  random.friction_jitter = 0.3;
  auto a = task->make_env(plain), b = task->make_env(random);
  int differ = 0;
  for (uint64_t seed = 0; seed < 6; ++seed) {
    a->reset(seed);
    b->reset(seed);
    // The same placement; only the 0.3 s settle differs a little with other masses and friction.
    const std::vector<double> pa = a->part_poses(), pb = b->part_poses();
    ASSERT_EQ(pa.size(), pb.size());
    for (size_t i = 0; i < pa.size(); ++i)
      EXPECT_NEAR(pa[i], pb[i], 1e-3) << "seed " << seed << " value " << i;
    EXPECT_EQ(a->instruction(), b->instruction());
    const int g = mj_name2id(a->model(), mjOBJ_GEOM, "cube");
    differ += a->model()->geom_rgba[4 * g + 1] != b->model()->geom_rgba[4 * g + 1];
    const int body = a->model()->geom_bodyid[g];
    EXPECT_NE(a->model()->body_mass[body], b->model()->body_mass[body]);
    EXPECT_NEAR(b->model()->body_mass[body] / a->model()->body_mass[body],
                b->model()->body_inertia[3 * body] / a->model()->body_inertia[3 * body], 1e-12);
    EXPECT_NE(a->model()->geom_friction[3 * g], b->model()->geom_friction[3 * g]);
  }
  EXPECT_GE(differ, 3) << "palette colours were drawn";
}

// The shipped evaluation initial states pin reset(): a change of the sampler, the scene or the
// physics that moves them is caught here (regenerate with `fluxvla sim init-states` on purpose).
TEST_F(EnvTest, ShippedEvaluationStatesAreReproduced) {
  for (const std::string& name : testing::shipped_task_names()) {
    SCOPED_TRACE(name);
    const auto file = fluxvla::testing::source_path("configs/sim/eval_states/" + name + ".json");
    ASSERT_TRUE(std::filesystem::exists(file)) << file << ": run `fluxvla sim init-states " << name << "`";
    const auto j = nlohmann::json::parse(io::read_whole_file(file));
    ASSERT_EQ(j.at("states").size(), 50u);
    const auto task = load_task(testing::sim_registry(), testing::shipped_task(name));
    auto env = task->make_env(testing::no_cameras());
    for (const auto& s : j.at("states")) {
      env->reset(s.at("seed").get<uint64_t>());
      const std::vector<double> want = s.at("poses").get<std::vector<double>>();
      const std::vector<double> got = env->part_poses();
      ASSERT_EQ(got.size(), want.size());
      for (size_t i = 0; i < got.size(); ++i)
        ASSERT_NEAR(got[i], want[i], 2e-6) << "seed " << s.at("seed") << " value " << i;
      EXPECT_EQ(env->instruction(), s.at("instruction").get<std::string>());
    }
  }
}

}  // namespace
}  // namespace fluxvla::sim
