// Goal predicates on constructed states (objects placed by hand, then mj_forward), LIBERO's
// definitions: On = above + contact + xy within 3 cm; In = inside the container's inner box;
// Lifted; Upright; Open / Closed by joint fraction; Grasped by both pads (through the expert).
#include "fluxvla/sim/predicates.h"

#include "fluxvla/core/error.h"
#include "fluxvla/sim/tabletop_env.h"
#include "sim_test_util.h"

namespace fluxvla::sim {
namespace {

class PredicatesTest : public fluxvla::testing::FluxvlaTest {
 protected:
  void SetUp() override {
    FluxvlaTest::SetUp();
    task_ = testing::task_from_yaml(testing::kPartsTask);
    env_ = task_->make_env(testing::no_cameras());
    env_->reset(0);
    env_ptr_ = dynamic_cast<TabletopEnv*>(env_.get());
    ASSERT_NE(env_ptr_, nullptr);
    initial_z_.assign(static_cast<size_t>(m()->nbody), 0.0);
    for (int b = 0; b < m()->nbody; ++b) initial_z_[static_cast<size_t>(b)] = d()->xpos[3 * b + 2];
  }
  const mjModel* m() const { return env_->model(); }
  mjData* d() { return env_->mutable_data(); }
  // Puts the cube's centre at (x, y, z) with a rotation of `angle` about `axis`, then settles
  // `steps` physics steps (0: just forward kinematics and contacts).
  void place_cube(double x, double y, double z, int steps = 0, std::array<double, 3> axis = {0, 0, 1},
                  double angle = 0) {
    double* q = d()->qpos + m()->jnt_qposadr[require_id(m(), mjOBJ_JOINT, "cube/joint", "test")];
    q[0] = x;
    q[1] = y;
    q[2] = z;
    const auto quat = quat_from_axis_angle(axis, angle);
    for (int i = 0; i < 4; ++i) q[3 + i] = quat[i];
    mju_zero(d()->qvel, m()->nv);
    for (int i = 0; i < steps; ++i) mj_step(m(), d());
    mj_forward(m(), d());
  }
  bool holds(const PredicateSpec& spec) {
    std::vector<std::pair<std::string, ContainerShape>> containers = {
        {"bin", ContainerShape{{0.07, 0.07, 0.05}}}};
    const BoundPredicate p(spec, m(), ArmContacts{env_ptr_->controller().pad_geoms()}, containers);
    return p.evaluate(m(), d(), initial_z_);
  }
  std::array<double, 3> pos(const char* body) const {
    const int b = require_id(m(), mjOBJ_BODY, body, "test");
    return {env_->data()->xpos[3 * b], env_->data()->xpos[3 * b + 1], env_->data()->xpos[3 * b + 2]};
  }

  std::unique_ptr<Task> task_;
  std::unique_ptr<Env> env_;
  TabletopEnv* env_ptr_ = nullptr;
  std::vector<double> initial_z_;
};

TEST_F(PredicatesTest, OnNeedsAboveContactAndCentring) {
  const auto plate = pos("plate");
  const PredicateSpec on{PredicateKind::kOn, "cube", "plate"};
  place_cube(plate[0] + 0.01, plate[1], 0.012 + 0.02 + 0.001, 200);
  EXPECT_TRUE(holds(on));
  place_cube(plate[0] + 0.04, plate[1], 0.012 + 0.02 + 0.001, 200);  // on the plate, 4 cm off centre
  EXPECT_FALSE(holds(on));
  EXPECT_TRUE(holds({PredicateKind::kOn, "cube", "plate", 0.05})) << "a larger xy_tolerance accepts it";
  place_cube(plate[0], plate[1], 0.1);  // above, centred, but not touching
  EXPECT_FALSE(holds(on));
  place_cube(0.2, 0.2, 0.02, 100);  // on the table
  EXPECT_FALSE(holds(on));
}

TEST_F(PredicatesTest, InIsInsideTheContainersInnerBox) {
  const auto bin = pos("bin");
  const PredicateSpec in{PredicateKind::kIn, "cube", "bin"};
  place_cube(bin[0] + 0.03, bin[1] - 0.03, 0.008 + 0.02 + 0.001, 200);
  EXPECT_TRUE(holds(in));
  place_cube(bin[0] + 0.09, bin[1], 0.021, 100);  // beside the bin
  EXPECT_FALSE(holds(in));
  place_cube(bin[0], bin[1], 0.2);  // above the walls
  EXPECT_FALSE(holds(in));
}

TEST_F(PredicatesTest, LiftedAndUpright) {
  const auto cube = pos("cube");
  place_cube(cube[0], cube[1], cube[2] + 0.04);
  EXPECT_FALSE(holds({PredicateKind::kLifted, "cube"}));
  place_cube(cube[0], cube[1], cube[2] + 0.06);
  EXPECT_TRUE(holds({PredicateKind::kLifted, "cube"}));
  place_cube(cube[0], cube[1], 0.021, 0, {1, 0, 0}, 0.2);
  EXPECT_TRUE(holds({PredicateKind::kUpright, "cube"}));
  place_cube(cube[0], cube[1], 0.021, 0, {1, 0, 0}, M_PI / 2);
  EXPECT_FALSE(holds({PredicateKind::kUpright, "cube"}));
}

TEST_F(PredicatesTest, OpenAndClosedAreFractionsOfTheJointRange) {
  const int j = require_id(m(), mjOBJ_JOINT, "drawer/slide", "test");
  const double hi = m()->jnt_range[2 * j + 1];
  auto set = [&](double fraction) {
    d()->qpos[m()->jnt_qposadr[j]] = fraction * hi;
    mj_forward(m(), d());
  };
  set(0.0);
  EXPECT_TRUE(holds({PredicateKind::kClosed, "drawer/slide"}));
  EXPECT_FALSE(holds({PredicateKind::kOpen, "drawer/slide"}));
  set(0.8);
  EXPECT_TRUE(holds({PredicateKind::kOpen, "drawer/slide"}));
  EXPECT_FALSE(holds({PredicateKind::kClosed, "drawer/slide"}));
  set(0.5);
  EXPECT_FALSE(holds({PredicateKind::kOpen, "drawer/slide"}));
  EXPECT_TRUE(holds({PredicateKind::kOpen, "drawer/slide", "", 0.4}));
}

TEST_F(PredicatesTest, GraspedWhenBothPadsTouch) {
  auto expert = env_->make_expert({});
  std::vector<double> a(7);
  const PredicateSpec grasped{PredicateKind::kGrasped, "cube"};
  EXPECT_FALSE(holds(grasped));
  bool seen = false;
  for (int t = 0; t < 120 && !seen; ++t) {
    ASSERT_TRUE(expert->act(*env_, a.data()));
    env_->step(a);
    seen = expert->phase().find("lift") != std::string::npos && holds(grasped);
  }
  EXPECT_TRUE(seen) << "the expert lifted the cube with both pads on it";
}

TEST_F(PredicatesTest, BadNamesAreErrors) {
  FLUXVLA_EXPECT_THROW_WITH(holds({PredicateKind::kOn, "cub", "plate"}), InvalidArgument, "On(cub, plate)",
                            "did you mean 'cube'");
  FLUXVLA_EXPECT_THROW_WITH(holds({PredicateKind::kIn, "cube", "plate"}), InvalidArgument, "not a container");
  FLUXVLA_EXPECT_THROW_WITH(holds({PredicateKind::kOpen, "cube/joint"}), InvalidArgument,
                            "not a slide or hinge");
  std::string bad = testing::kPartsTask;
  bad.replace(bad.find("{predicate: On, object: cube, target: plate}"), 44, "{predicate: On, object: cube}");
  FLUXVLA_EXPECT_THROW_WITH(testing::task_from_yaml(bad), ConfigError, "goal[0].target", "On needs a target");
}

}  // namespace
}  // namespace fluxvla::sim
