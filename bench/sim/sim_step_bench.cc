// Control-step time of a registered sim task, stepping and rendering the way a policy rollout
// does (driven by bench/sim/sim_bench.py aloha, which times gym-aloha's env.step beside it).
//
//   sim_step_bench TASK.yaml MODE CAMERAS WIDTH HEIGHT STEPS WARMUP SEED ACTION [DUMP_DIR]
//     MODE     env        the env's own renderer (datagen / eval settings: no shadows, reflections
//                         or skybox, offsamples 0): make_env({.cameras, .image_width,
//                         .image_height}), per control step env->step(action) + env->observe(&obs)
//              gym_aloha  the env without cameras (observe writes state only) plus one
//                         sim::CameraRenderer per camera on a copy of the env's model with
//                         dm_control's render settings as gym-aloha's scene gets them: shadows and
//                         reflections on, offsamples as the scene sets it (gym-aloha's
//                         scene.xml: 4); the skybox
//                         stays off (our renderer has no switch for it; the ALOHA scenes define no
//                         skybox texture, so nothing is drawn either way)
//              none       no rendering: env->step + env->observe (state, joints, object poses)
//     CAMERAS  comma-separated model camera names (ignored for none), e.g. top or
//              top,angle,front_close
//     ACTION   expert: the scripted expert's actions (after it gives up, its last action held);
//              or a comma-separated list of action_dim values held fixed (e.g. the start pose)
//     DUMP_DIR when given: writes qpos0.npy [nq], qvel0.npy [nv], ctrl0.npy [nu] f64 (after reset),
//              qpos_final.npy [nq] f64 (after the timed steps) and frame0_<camera>.npy [H, W, 3] u8 (the
//              first observation's image of each camera, after reset) for the agreement checks.
//   Timed per control step (after WARMUP untimed ones): step (physics: 10 substeps of 2 ms for
//   ALOHA, mj_forward, reward / success) and observe (render + state), separately.
//   Prints JSON {steps, step_ms, observe_ms, total_ms (medians over the steps and their means), ...}.
// Threads: one (MuJoCo on the calling thread); llvmpipe's rasterizer threads follow LP_NUM_THREADS.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <numeric>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "fluxvla/core/error.h"
#include "fluxvla/core/registry.h"
#include "fluxvla/core/sample.h"
#include "fluxvla/io/npy.h"
#include "fluxvla/sim/datagen.h"
#include "fluxvla/sim/env.h"
#include "fluxvla/sim/renderer.h"
#include "fluxvla/sim/sim.h"

using namespace fluxvla;
using nlohmann::ordered_json;
namespace fs = std::filesystem;

namespace {

double now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  if (s.empty()) return out;
  size_t start = 0;
  while (true) {
    const size_t k = s.find(sep, start);
    out.push_back(s.substr(start, k == std::string::npos ? std::string::npos : k - start));
    if (k == std::string::npos) break;
    start = k + 1;
  }
  return out;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}
double mean(const std::vector<double>& v) {
  return std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size());
}

int run(int argc, char** argv) {
  if (argc != 10 && argc != 11) {
    std::fprintf(stderr, "usage: see the comment at the top of bench/sim/sim_step_bench.cc\n");
    return 2;
  }
  const std::string task_path = argv[1], mode = argv[2];
  const std::vector<std::string> cameras = mode == "none" ? std::vector<std::string>{} : split(argv[3], ',');
  const int width = std::stoi(argv[4]), height = std::stoi(argv[5]);
  const int steps = std::stoi(argv[6]), warmup = std::stoi(argv[7]);
  const uint64_t seed = std::stoull(argv[8]);
  const std::string action_arg = argv[9];
  const std::string dump_dir = argc == 11 ? argv[10] : "";
  if (mode != "env" && mode != "gym_aloha" && mode != "none")
    throw InvalidArgument("MODE: env | gym_aloha | none");

  Registry registry;
  sim::register_sim(registry);
  auto task = sim::load_task(registry, task_path);
  const bool own_renderer = mode == "env";
  auto env = task->make_env({.cameras = own_renderer ? cameras : std::vector<std::string>{},
                             .image_width = width,
                             .image_height = height});
  // gym_aloha mode: a model copy for the renderers (offsamples and the offscreen size edited on
  // the copy, the env's own model untouched); it renders the env's mjData.
  sim::ModelPtr render_model;
  std::vector<std::unique_ptr<sim::CameraRenderer>> renderers;
  std::vector<int> camera_ids;
  if (mode == "gym_aloha") {
    render_model.reset(mj_copyModel(nullptr, env->model()));
    // The env made without cameras keeps the scene's MSAA samples (gym-aloha's scene.xml: 4).
    sim::prepare_offscreen(render_model.get(), width, height, env->model()->vis.quality.offsamples);
    for (const std::string& c : cameras) {
      camera_ids.push_back(sim::require_id(render_model.get(), mjOBJ_CAMERA, c, "sim_step_bench"));
      renderers.push_back(std::make_unique<sim::CameraRenderer>(
          render_model.get(),
          sim::RenderOptions{.width = width, .height = height, .shadows = true, .reflections = true}));
    }
  }
  env->reset(seed);
  const int action_dim = env->info().action_dim;
  std::vector<double> action(static_cast<size_t>(action_dim));
  std::unique_ptr<sim::Expert> expert;
  if (action_arg == "expert") {
    expert = env->make_expert({.seed = seed});
  } else {
    const std::vector<std::string> v = split(action_arg, ',');
    if (static_cast<int>(v.size()) != action_dim)
      throw InvalidArgument(fmt::format("ACTION: {} values, the task takes {}", v.size(), action_dim));
    for (int i = 0; i < action_dim; ++i)
      action[static_cast<size_t>(i)] = std::stod(v[static_cast<size_t>(i)]);
  }
  const mjModel* m = env->model();
  std::vector<double> qpos0(env->data()->qpos, env->data()->qpos + m->nq);
  std::vector<Array> images(cameras.size());
  Sample obs;
  auto observe = [&] {
    env->observe(&obs);
    for (size_t c = 0; c < renderers.size(); ++c)
      renderers[c]->render(env->data(), camera_ids[c], &images[c]);
  };
  observe();
  if (!dump_dir.empty()) {
    fs::create_directories(dump_dir);
    io::write_npy(fs::path(dump_dir) / "qpos0.npy", Array::from_vector(qpos0, {m->nq}));
    io::write_npy(
        fs::path(dump_dir) / "qvel0.npy",
        Array::from_vector(std::vector<double>(env->data()->qvel, env->data()->qvel + m->nv), {m->nv}));
    io::write_npy(
        fs::path(dump_dir) / "ctrl0.npy",
        Array::from_vector(std::vector<double>(env->data()->ctrl, env->data()->ctrl + m->nu), {m->nu}));
    for (size_t c = 0; c < cameras.size(); ++c) {
      const Array& img = own_renderer ? obs.array("observation.images." + env->cameras()[c]) : images[c];
      io::write_npy(fs::path(dump_dir) / fmt::format("frame0_{}.npy", cameras[c]), img);
    }
  }
  bool expert_active = expert != nullptr;
  int64_t expert_steps = 0;
  std::vector<double> step_s, observe_s;
  for (int k = 0; k < warmup + steps; ++k) {
    if (expert_active) {
      if (expert->act(*env, action.data()))
        ++expert_steps;
      else
        expert_active = false;  // holds its last action
    }
    const double t0 = now_s();
    env->step(action);
    const double t1 = now_s();
    observe();
    const double t2 = now_s();
    if (k >= warmup) {
      step_s.push_back(t1 - t0);
      observe_s.push_back(t2 - t1);
    }
  }
  std::vector<double> total_s(step_s.size());
  for (size_t i = 0; i < step_s.size(); ++i) total_s[i] = step_s[i] + observe_s[i];
  if (!dump_dir.empty())
    io::write_npy(
        fs::path(dump_dir) / "qpos_final.npy",
        Array::from_vector(std::vector<double>(env->data()->qpos, env->data()->qpos + m->nq), {m->nq}));
  ordered_json j;
  j["mode"] = mode;
  j["cameras"] = cameras;
  j["width"] = width;
  j["height"] = height;
  j["steps"] = steps;
  j["warmup"] = warmup;
  j["expert_steps"] = expert_steps;
  j["step_ms_median"] = 1000 * median(step_s);
  j["observe_ms_median"] = 1000 * median(observe_s);
  j["total_ms_median"] = 1000 * median(total_s);
  j["step_ms_mean"] = 1000 * mean(step_s);
  j["observe_ms_mean"] = 1000 * mean(observe_s);
  j["total_ms_mean"] = 1000 * mean(total_s);
  j["substeps_per_step"] = static_cast<int>(std::lround(1.0 / env->info().control_hz / m->opt.timestep));
  j["timestep"] = m->opt.timestep;
  j["mujoco"] = mj_versionString();
  j["lp_num_threads"] = std::getenv("LP_NUM_THREADS") ? std::getenv("LP_NUM_THREADS") : "unset";
  std::printf("%s\n", j.dump().c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "sim_step_bench: %s\n", e.what());
    return 1;
  }
}
