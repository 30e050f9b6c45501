// Headless rendering: frames show the scene (the red cube is where the camera sees it), the EGL
// and OSMesa backends agree, bad requests are errors naming the problem.
#include "fluxvla/sim/renderer.h"

#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>

#include "fluxvla/core/error.h"
#include "fluxvla/io/atomic_file_writer.h"
#include "sim_test_util.h"

namespace fluxvla::sim {
namespace {

class RenderTest : public fluxvla::testing::FluxvlaTest {};

int64_t red_pixels(const Array& rgb) {
  const auto p = rgb.span<uint8_t>();
  int64_t n = 0;
  for (size_t i = 0; i + 2 < p.size(); i += 3) n += p[i] > 150 && p[i + 1] < 80 && p[i + 2] < 80;
  return n;
}

TEST_F(RenderTest, FramesShowTheSceneAndAreDeterministic) {
  const auto task = testing::shipped("lift_cube");
  EnvOptions o;
  o.image_width = 96;
  o.image_height = 64;
  auto env = task->make_env(o);
  env->reset(3);
  Sample obs;
  env->observe(&obs);
  const Array& agent = obs.array("observation.images.agentview");
  ASSERT_EQ(agent.shape(), (Shape{64, 96, 3}));
  EXPECT_GT(red_pixels(agent), 5) << "the red cube is in view";
  EXPECT_EQ(obs.array("observation.images.wrist").shape(), (Shape{64, 96, 3}));
  // The same state renders the same pixels; moving the cube away changes them.
  Sample again;
  env->observe(&again);
  EXPECT_TRUE(agent.equals(again.array("observation.images.agentview")));
  env->reset(4);
  env->observe(&again);
  EXPECT_FALSE(agent.equals(again.array("observation.images.agentview")));
}

// One GL backend per process (MuJoCo loads its GL functions once), so each backend renders in a
// child process of its own; both are Mesa's llvmpipe here and give the same pixels.
TEST_F(RenderTest, EglAndOsMesaAgree) {
  if (process_gl_backend() != GlBackend::kAuto) {
    GTEST_SKIP() << "children would inherit this process's GL backend; CTest runs this test alone as "
                    "sim_render_backends_test";
  }
  fluxvla::testing::TempDir dir;
  const GlBackend backends[2] = {GlBackend::kEgl, GlBackend::kOsMesa};
  std::string frames[2];
  for (int b = 0; b < 2; ++b) {
    const auto out = dir.path() / ("frame" + std::to_string(b));
    std::fflush(nullptr);
    const pid_t pid = fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      int code = 0;
      try {
        const auto task = testing::shipped("cube_on_plate");
        EnvOptions o;
        o.cameras = std::vector<std::string>{"agentview"};
        o.image_width = o.image_height = 64;
        o.gl = backends[b];
        auto env = task->make_env(o);
        env->reset(0);
        Sample obs;
        env->observe(&obs);
        const Array& rgb = obs.array("observation.images.agentview");
        io::write_file_atomically(out, std::string(static_cast<const char*>(rgb.raw()), rgb.nbytes()));
      } catch (const std::exception& e) {
        io::write_file_atomically(out.string() + ".error", e.what());
        code = 1;
      }
      _exit(code);
    }
    int status = 0;
    waitpid(pid, &status, 0);
    ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0)
        << "backend " << b << ": "
        << (std::filesystem::exists(out.string() + ".error") ? io::read_whole_file(out.string() + ".error")
                                                             : "crashed");
    frames[b] = io::read_whole_file(out);
  }
  ASSERT_EQ(frames[0].size(), 64u * 64u * 3u);
  ASSERT_EQ(frames[1].size(), frames[0].size());
  int worst = 0;
  int64_t differ = 0;
  for (size_t i = 0; i < frames[0].size(); ++i) {
    const int d = std::abs(int(uint8_t(frames[0][i])) - int(uint8_t(frames[1][i])));
    worst = std::max(worst, d);
    differ += d > 8;
  }
  EXPECT_LT(static_cast<double>(differ) / static_cast<double>(frames[0].size()), 0.02)
      << "worst difference " << worst;
}

TEST_F(RenderTest, AProcessKeepsItsFirstBackend) {
  const auto task = testing::shipped("lift_cube");
  EnvOptions o;
  o.cameras = std::vector<std::string>{"agentview"};
  o.image_width = o.image_height = 32;
  auto env = task->make_env(o);  // the process's first backend (egl here)
  o.gl = GlBackend::kOsMesa;
  FLUXVLA_EXPECT_THROW_WITH(task->make_env(o), InvalidArgument, "already renders through egl",
                            "one backend per process");
}

TEST_F(RenderTest, BadRequestsAreErrors) {
  const auto task = testing::shipped("lift_cube");
  EnvOptions o;
  o.cameras = std::vector<std::string>{"agentveiw"};
  FLUXVLA_EXPECT_THROW_WITH(task->make_env(o), InvalidArgument, "no camera 'agentveiw'",
                            "did you mean 'agentview'");
  EXPECT_THROW(parse_gl_backend("vulkan"), InvalidArgument);
  auto env = task->make_env(testing::no_cameras());
  env->reset(0);
  Array rgb;
  FLUXVLA_EXPECT_THROW_WITH(env->render("nope", &rgb), InvalidArgument, "no camera 'nope'");
  const ModelPtr copy(mj_copyModel(nullptr, env->model()));
  copy->vis.global.offwidth = 32;
  FLUXVLA_EXPECT_THROW_WITH(CameraRenderer(copy.get(), {.width = 64, .height = 64}), InvalidArgument,
                            "offscreen buffer", "prepare_offscreen");
}

}  // namespace
}  // namespace fluxvla::sim
