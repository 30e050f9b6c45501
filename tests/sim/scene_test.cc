// Scene composition: parts are named, cameras look where they are told, joints move along the
// axes they declare, the exported MJCF recompiles to the same model, unknown names are errors.
#include "fluxvla/sim/scene.h"

#include <cmath>
#include <fstream>

#include "fluxvla/core/error.h"
#include "fluxvla/io/atomic_file_writer.h"
#include "fluxvla/sim/panda_arm.h"
#include "sim_test_util.h"

namespace fluxvla::sim {
namespace {

class SceneTest : public fluxvla::testing::FluxvlaTest {};

SceneBuilder full_scene() {
  SceneBuilder scene("scene_test");
  scene.add_table({});
  add_panda_arm(&scene, {});
  scene.add_object({.name = "cube"});
  scene.add_object({.name = "ball", .shape = ObjectShape::kSphere, .size = {0.02, 0, 0}});
  scene.add_fixture({.name = "plate", .kind = FixtureKind::kPlate, .pos = {0.1, 0.15, 0}});
  scene.add_fixture(
      {.name = "bin", .kind = FixtureKind::kBin, .pos = {0.1, -0.2, 0}, .size = {0.07, 0.07, 0.05}});
  scene.add_fixture(
      {.name = "drawer", .kind = FixtureKind::kDrawer, .pos = {0.3, 0.3, 0}, .size = {0.1, 0.12, 0.06}});
  scene.add_fixture(
      {.name = "box", .kind = FixtureKind::kLidBox, .pos = {-0.2, 0.3, 0}, .size = {0.06, 0.06, 0.04}});
  scene.add_camera({.name = "agentview", .pos = {0.6, 0.1, 0.5}, .target = {0.0, -0.05, 0.02}});
  scene.add_lights();
  return scene;
}

TEST_F(SceneTest, PartsAreNamedAndTheArmIsComplete) {
  SceneBuilder scene = full_scene();
  const ModelPtr m = scene.compile();
  for (const char* body :
       {"cube", "ball", "plate", "bin", "drawer", "drawer/drawer", "box/lid", "robot/hand"})
    EXPECT_GE(mj_name2id(m.get(), mjOBJ_BODY, body), 0) << body;
  for (const char* joint : {"cube/joint", "drawer/slide", "box/hinge", "robot/joint7", "robot/finger_left"})
    EXPECT_GE(mj_name2id(m.get(), mjOBJ_JOINT, joint), 0) << joint;
  EXPECT_EQ(m->nu, 8);  // seven joint servos and the gripper
  EXPECT_GE(mj_name2id(m.get(), mjOBJ_CAMERA, "robot/wrist"), 0);
  EXPECT_DOUBLE_EQ(m->opt.timestep, 0.002);
  EXPECT_EQ(m->opt.integrator, mjINT_IMPLICITFAST);
  FLUXVLA_EXPECT_THROW_WITH(require_id(m.get(), mjOBJ_BODY, "cub", "test"), InvalidArgument, "no body 'cub'",
                            "did you mean 'cube'");
}

TEST_F(SceneTest, CamerasLookAtTheirTarget) {
  SceneBuilder scene = full_scene();
  const ModelPtr m = scene.compile();
  DataPtr d = make_data(m.get());
  mj_forward(m.get(), d.get());
  const int cam = require_id(m.get(), mjOBJ_CAMERA, "agentview", "test");
  const double* R = d->cam_xmat + 9 * cam;  // columns: x, y, z; the view direction is -z
  const double view[3] = {-R[2], -R[5], -R[8]};
  double to_target[3] = {0.0 - 0.6, -0.05 - 0.1, 0.02 - 0.5};
  const double n =
      std::sqrt(to_target[0] * to_target[0] + to_target[1] * to_target[1] + to_target[2] * to_target[2]);
  for (double& x : to_target) x /= n;
  EXPECT_NEAR(view[0] * to_target[0] + view[1] * to_target[1] + view[2] * to_target[2], 1.0, 1e-9);
  EXPECT_GT(R[7], 0) << "the image's up axis points up";
}

// Regression: mjs_addJoint starts with axis (0, 0, 1); a finger that set only its y component
// slid diagonally down into the table.
TEST_F(SceneTest, JointsMoveAlongTheirDeclaredAxes) {
  SceneBuilder scene = full_scene();
  const ModelPtr m = scene.compile();
  DataPtr d = make_data(m.get());
  mj_forward(m.get(), d.get());
  const int hand = require_id(m.get(), mjOBJ_BODY, "robot/hand", "test");
  const int finger = require_id(m.get(), mjOBJ_BODY, "robot/finger_left_body", "test");
  auto local = [&] {
    const double* R = d->xmat + 9 * hand;
    double dp[3], out[3];
    for (int i = 0; i < 3; ++i) dp[i] = d->xpos[3 * finger + i] - d->xpos[3 * hand + i];
    for (int i = 0; i < 3; ++i) out[i] = R[i] * dp[0] + R[3 + i] * dp[1] + R[6 + i] * dp[2];
    return std::array<double, 3>{out[0], out[1], out[2]};
  };
  const auto closed = local();
  d->qpos[m->jnt_qposadr[require_id(m.get(), mjOBJ_JOINT, "robot/finger_left", "test")]] = 0.03;
  mj_forward(m.get(), d.get());
  const auto open = local();
  EXPECT_NEAR(open[1] - closed[1], 0.03, 1e-9);
  EXPECT_NEAR(open[0] - closed[0], 0.0, 1e-9);
  EXPECT_NEAR(open[2] - closed[2], 0.0, 1e-9);
  // The drawer slides out along the cabinet's -x axis.
  const int drawer = require_id(m.get(), mjOBJ_BODY, "drawer/drawer", "test");
  const double x0 = d->xpos[3 * drawer], z0 = d->xpos[3 * drawer + 2];
  d->qpos[m->jnt_qposadr[require_id(m.get(), mjOBJ_JOINT, "drawer/slide", "test")]] = 0.1;
  mj_forward(m.get(), d.get());
  EXPECT_NEAR(d->xpos[3 * drawer] - x0, -0.1, 1e-9);
  EXPECT_NEAR(d->xpos[3 * drawer + 2] - z0, 0.0, 1e-9);
}

TEST_F(SceneTest, ExportedMjcfRecompilesToTheSameModel) {
  SceneBuilder scene = full_scene();
  const ModelPtr m = scene.compile();
  fluxvla::testing::TempDir dir;
  const auto path = dir.write("scene.xml", scene.to_mjcf());
  const ModelPtr again = load_mjcf(path);
  EXPECT_EQ(again->nq, m->nq);
  EXPECT_EQ(again->nbody, m->nbody);
  EXPECT_EQ(again->ngeom, m->ngeom);
  EXPECT_EQ(again->nu, m->nu);
  EXPECT_EQ(again->neq, m->neq);
  // MJCF stores numbers with 6 significant digits.
  for (int i = 0; i < m->ngeom * 3; ++i)
    EXPECT_NEAR(again->geom_size[i], m->geom_size[i], 1e-6 * (1 + m->geom_size[i])) << i;
  FLUXVLA_EXPECT_THROW_WITH(
      load_mjcf(dir.write("bad.xml", "<mujoco><worldbody><geom type='box'/></worldbody>")), FormatError,
      "bad.xml");
}

// `fluxvla sim export TASK --seed S`: the scene as reset(S) leaves it, reproducible in any MuJoCo
// (the keyframe "initial" restores the episode's qpos; fixtures sit at their drawn poses).
TEST_F(SceneTest, ExportAtASeedReproducesThatEpisodesStart) {
  for (const char* name : {"cube_in_bin", "aloha_insertion"}) {
    SCOPED_TRACE(name);
    const auto task = testing::shipped(name);
    auto env = task->make_env(testing::no_cameras());
    env->reset(1000003);
    fluxvla::testing::TempDir dir;
    const auto path = dir.path() / "scene.xml";
    io::write_file_atomically(path, task->scene_mjcf_at(1000003));
    const ModelPtr m = load_mjcf(path);
    DataPtr d = make_data(m.get());
    const int key = require_id(m.get(), mjOBJ_KEY, "initial", "test");
    mj_resetDataKeyframe(m.get(), d.get(), key);
    mj_forward(m.get(), d.get());
    std::vector<std::string> parts = env->info().objects;
    parts.insert(parts.end(), env->info().fixtures.begin(), env->info().fixtures.end());
    for (const std::string& part : parts) {
      const int b = require_id(m.get(), mjOBJ_BODY, part, "test");
      const int e = require_id(env->model(), mjOBJ_BODY, part, "test");
      for (int i = 0; i < 3; ++i) EXPECT_NEAR(d->xpos[3 * b + i], env->data()->xpos[3 * e + i], 1e-5) << part;
    }
  }
}

TEST_F(SceneTest, ShippedTasksExportTheirScenes) {
  for (const char* name : {"cube_on_plate", "aloha_transfer_cube"}) {
    const auto task = testing::shipped(name);
    EXPECT_NE(task->scene_mjcf().find("<mujoco"), std::string::npos) << name;
  }
}

}  // namespace
}  // namespace fluxvla::sim
