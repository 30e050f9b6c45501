// Our side of bench/sim/sim_bench.py's datagen comparison, outside the dataset generator itself:
// the replay source for the Python baseline, physics-only and render-only timings, and encoder
// timings, each on the same inputs the Python side gets. Prints one JSON object on stdout.
//
//   sim_physics_bench episodes TASK.yaml OUT_DIR WIDTH HEIGHT CAMERAS SEED [SEED ...]
//     Per seed, the scripted expert's rollout as `fluxvla datagen sim` runs it (sim::record_episode's
//     loop: reset(seed), observe, expert act, step, until success / done / the expert giving up)
//     on an env with CAMERAS (comma-separated model names) at WIDTH x HEIGHT, or none for "-"
//     (rendering does not touch the physics: the benchmark checks the rollouts against the
//     dataset's joint states bit for bit). Writes OUT_DIR/seed_<s>/:
//       body_pos.npy [nbody, 3] f64, body_quat.npy [nbody, 4] f64, cam_pos.npy [ncam, 3] f64,
//       geom_rgba.npy [ngeom, 4] f32, light_diffuse.npy [nlight, 3] f32: the model fields reset()
//         edits (fixture placement, appearance randomization), after reset(seed);
//       states.npy [T + 1, nstate] f64: mj_getState(mjSTATE_INTEGRATION) after reset and after each
//         control step (time, qpos, qvel, act, history, plugin, ctrl, applied forces, eq_active,
//         mocap, userdata, qacc_warmstart: everything mj_step reads);
//       ctrl.npy [T, nu] f64: data->ctrl during control step t (the IK's servo targets; mj_step does
//         not write ctrl, and the task has no moving fixtures, so it is constant over the substeps);
//       joint_state.npy [T, joint_dim] f32: observation.joint_state of frame t (before step t), as
//         the dataset stores it.
//     JSON: {nstate, nu, nq, nbody, substeps, timestep, episodes: [{seed, steps, success}]}.
//   sim_physics_bench physics TASK.yaml SCENE.xml EPISODE_DIR REPEATS SEED [SEED ...]
//     Physics only: per episode, from states[0] (model fields restored), per control step ctrl[t]
//     then `substeps` mj_step calls; no mj_forward, no rendering, no observation. Timed: the
//     replay loops of all episodes (one repeat = all episodes once), on the task's compiled model
//     (what the env steps). Then, untimed, the same replay on SCENE.xml loaded with mj_loadXML
//     (the model Python loads). Writes EPISODE_DIR/seed_<s>/final_qpos_{task,xml}.npy [nq] f64.
//     JSON: {steps, seconds: [per repeat], steps_per_s: [per repeat]}.
//   sim_physics_bench render TASK.yaml EPISODE_DIR WIDTH HEIGHT DUMP_EVERY CAMERA[,CAMERA...] MODEL SEED
//   [SEED ...]
//     Render only. MODEL = task: an env with those cameras (the env's own renderer, datagen's
//     settings: no shadows, reflections or skybox, offsamples 0); MODEL = SCENE.xml: that MJCF
//     loaded with mj_loadXML and a CameraRenderer with the same settings. Per state t of each
//     episode: mj_setState + mj_forward (untimed), then each camera rendered into its frame
//     (timed, summed). Every DUMP_EVERY-th state (t % DUMP_EVERY == 0) of each episode is written,
//     raw, to EPISODE_DIR/seed_<s>/render_[xml_]<camera>.npy [K, H, W, 3] u8 ('/' in a camera name
//     becomes '_'), with render_index.npy [K] i64. JSON: {images, seconds, ms_per_image, model}.
//   sim_physics_bench encode FRAMES.npy OUT.mp4 CODEC CRF PRESET REPEATS
//     Encoder only: uint8 [N, H, W, 3] frames encoded with the datagen's options (io::encode_video,
//     g = 2, one thread requested, fps 20), PRESET "default" (the datagen's: none set, the
//     encoder's own; SVT-AV1 1.4.1's is 10) or an encoder preset, REPEATS times;
//     JSON {frames, preset, seconds: [...], encoder}.
// Threads: MuJoCo steps on the calling thread; the encoder is asked for one thread (SVT-AV1 keeps
// worker threads of its own regardless); Mesa's llvmpipe rasterizer threads follow LP_NUM_THREADS
// in the environment (the driver reads it). Errors: a message on stderr, exit status 1.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "fluxvla/core/error.h"
#include "fluxvla/core/registry.h"
#include "fluxvla/core/sample.h"
#include "fluxvla/io/npy.h"
#include "fluxvla/io/video_encoder.h"
#include "fluxvla/sim/datagen.h"
#include "fluxvla/sim/env.h"
#include "fluxvla/sim/renderer.h"
#include "fluxvla/sim/sim.h"

using namespace fluxvla;
using nlohmann::ordered_json;
namespace fs = std::filesystem;

namespace {

constexpr int kStateSig = mjSTATE_INTEGRATION;

double now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

std::unique_ptr<sim::Task> load(const std::string& path) {
  Registry registry;
  sim::register_sim(registry);
  return sim::load_task(registry, path);
}

template <class T>
Array copy_array(const T* values, DType dtype, Shape shape) {
  Array a = Array::uninitialized(dtype, shape);
  std::memcpy(a.raw_mutable(), values, a.nbytes());
  return a;
}

std::vector<std::string> split(const std::string& s, char sep);

fs::path seed_dir(const fs::path& root, uint64_t seed) { return root / fmt::format("seed_{}", seed); }

// The model fields reset() edits, restored onto `model` (same structure).
void restore_model_fields(const fs::path& dir, mjModel* model) {
  auto put = [&](const char* name, auto* field, size_t count) {
    const Array a = io::read_npy(dir / name);
    if (a.nbytes() != count * sizeof(*field))
      throw FormatError(
          fmt::format("{}: {} bytes, the model has {}", name, a.nbytes(), count * sizeof(*field)));
    std::memcpy(field, a.raw(), a.nbytes());
  };
  put("body_pos.npy", model->body_pos, 3 * static_cast<size_t>(model->nbody));
  put("body_quat.npy", model->body_quat, 4 * static_cast<size_t>(model->nbody));
  put("cam_pos.npy", model->cam_pos, 3 * static_cast<size_t>(model->ncam));
  put("geom_rgba.npy", model->geom_rgba, 4 * static_cast<size_t>(model->ngeom));
  put("light_diffuse.npy", model->light_diffuse, 3 * static_cast<size_t>(model->nlight));
}

int episodes(const std::string& task_path, const fs::path& out, int width, int height,
             const std::vector<std::string>& cameras, const std::vector<uint64_t>& seeds) {
  auto task = load(task_path);
  auto env = task->make_env({.cameras = cameras, .image_width = width, .image_height = height});
  const mjModel* m = env->model();
  const int nstate = mj_stateSize(m, kStateSig);
  ordered_json j;
  j["nstate"] = nstate;
  j["nu"] = m->nu;
  j["nq"] = m->nq;
  j["nbody"] = m->nbody;
  j["timestep"] = m->opt.timestep;
  j["substeps"] = static_cast<int>(std::lround(1.0 / env->info().control_hz / m->opt.timestep));
  j["episodes"] = ordered_json::array();
  for (const uint64_t seed : seeds) {
    env->reset(seed);
    auto expert = env->make_expert({.seed = seed});
    const fs::path dir = seed_dir(out, seed);
    fs::create_directories(dir);
    io::write_npy(dir / "body_pos.npy", copy_array(m->body_pos, DType::kFloat64, {m->nbody, 3}));
    io::write_npy(dir / "body_quat.npy", copy_array(m->body_quat, DType::kFloat64, {m->nbody, 4}));
    io::write_npy(dir / "cam_pos.npy", copy_array(m->cam_pos, DType::kFloat64, {m->ncam, 3}));
    io::write_npy(dir / "geom_rgba.npy", copy_array(m->geom_rgba, DType::kFloat32, {m->ngeom, 4}));
    io::write_npy(dir / "light_diffuse.npy", copy_array(m->light_diffuse, DType::kFloat32, {m->nlight, 3}));
    std::vector<double> states, ctrl;
    std::vector<float> joints;
    std::vector<double> state(static_cast<size_t>(nstate));
    mj_getState(m, env->data(), state.data(), kStateSig);
    states.insert(states.end(), state.begin(), state.end());
    std::vector<double> action(static_cast<size_t>(env->info().action_dim));
    bool success = false;
    int64_t steps = 0;
    while (true) {
      Sample obs;
      env->observe(&obs);
      if (!expert->act(*env, action.data())) break;
      const sim::StepResult r = env->step(action);
      const auto js = obs.array("observation.joint_state").span<float>();
      joints.insert(joints.end(), js.begin(), js.end());
      ctrl.insert(ctrl.end(), env->data()->ctrl, env->data()->ctrl + m->nu);
      mj_getState(m, env->data(), state.data(), kStateSig);
      states.insert(states.end(), state.begin(), state.end());
      ++steps;
      if (r.success) success = true;
      if (r.success || r.done) break;
    }
    io::write_npy(dir / "states.npy", Array::from_vector(states, {steps + 1, nstate}));
    io::write_npy(dir / "ctrl.npy", Array::from_vector(ctrl, {steps, m->nu}));
    io::write_npy(dir / "joint_state.npy", Array::from_vector(joints, {steps, env->info().joint_dim}));
    j["episodes"].push_back({{"seed", seed}, {"steps", steps}, {"success", success}});
  }
  std::printf("%s\n", j.dump().c_str());
  return 0;
}

struct Episode {
  uint64_t seed = 0;
  fs::path dir;
  Array states, ctrl;
};

std::vector<Episode> read_episodes(const fs::path& root, const std::vector<uint64_t>& seeds) {
  std::vector<Episode> out;
  for (const uint64_t s : seeds) {
    Episode e;
    e.seed = s;
    e.dir = seed_dir(root, s);
    e.states = io::read_npy(e.dir / "states.npy");
    e.ctrl = io::read_npy(e.dir / "ctrl.npy");
    out.push_back(std::move(e));
  }
  return out;
}

// Replays one episode's controls from its first state; returns the mj_step calls made.
int64_t replay(const mjModel* m, mjData* d, const Episode& e, int substeps) {
  mj_setState(m, d, e.states.span<double>().data(), kStateSig);
  const int64_t steps = e.ctrl.dim(0);
  const double* ctrl = e.ctrl.span<double>().data();
  for (int64_t t = 0; t < steps; ++t) {
    std::memcpy(d->ctrl, ctrl + t * m->nu, sizeof(double) * static_cast<size_t>(m->nu));
    for (int s = 0; s < substeps; ++s) mj_step(m, d);
  }
  return steps * substeps;
}

int physics(const std::string& task_path, const std::string& xml, const fs::path& root, int repeats,
            const std::vector<uint64_t>& seeds) {
  auto task = load(task_path);
  auto env = task->make_env({.cameras = std::vector<std::string>{}});
  const int substeps =
      static_cast<int>(std::lround(1.0 / env->info().control_hz / env->model()->opt.timestep));
  const std::vector<Episode> eps = read_episodes(root, seeds);
  // The env's model copy, with each episode's reset-time fields restored before its replay.
  mjModel* m = const_cast<mjModel*>(env->model());
  mjData* d = env->mutable_data();
  ordered_json j;
  j["seconds"] = ordered_json::array();
  j["steps_per_s"] = ordered_json::array();
  int64_t steps = 0;
  for (int r = 0; r < repeats; ++r) {
    double seconds = 0;
    steps = 0;
    for (const Episode& e : eps) {
      restore_model_fields(e.dir, m);
      const double t0 = now_s();
      steps += replay(m, d, e, substeps);
      seconds += now_s() - t0;
      if (r == 0) io::write_npy(e.dir / "final_qpos_task.npy", copy_array(d->qpos, DType::kFloat64, {m->nq}));
    }
    j["seconds"].push_back(seconds);
    j["steps_per_s"].push_back(static_cast<double>(steps) / seconds);
  }
  j["steps"] = steps;
  char error[1000] = "";
  sim::ModelPtr xm(mj_loadXML(xml.c_str(), nullptr, error, sizeof(error)));
  if (!xm) throw FormatError(fmt::format("{}: {}", xml, error));
  sim::DataPtr xd(mj_makeData(xm.get()));
  for (const Episode& e : eps) {
    restore_model_fields(e.dir, xm.get());
    replay(xm.get(), xd.get(), e, substeps);
    io::write_npy(e.dir / "final_qpos_xml.npy", copy_array(xd->qpos, DType::kFloat64, {xm->nq}));
  }
  j["mujoco"] = mj_versionString();
  std::printf("%s\n", j.dump().c_str());
  return 0;
}

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  size_t start = 0;
  while (true) {
    const size_t k = s.find(sep, start);
    out.push_back(s.substr(start, k == std::string::npos ? std::string::npos : k - start));
    if (k == std::string::npos) break;
    start = k + 1;
  }
  return out;
}

int render(const std::string& task_path, const fs::path& root, int width, int height, int dump_every,
           const std::vector<std::string>& cameras, const std::string& model_source,
           const std::vector<uint64_t>& seeds) {
  auto task = load(task_path);
  const bool xml = model_source != "task";
  auto env = task->make_env(
      {.cameras = xml ? std::vector<std::string>{} : cameras, .image_width = width, .image_height = height});
  // MODEL = SCENE.xml: the exported MJCF (mj_loadXML), rendered by a CameraRenderer with the env's
  // settings, to separate the MJCF's rounding from the renderers in the agreement check.
  sim::ModelPtr xml_model;
  sim::DataPtr xml_data;
  std::unique_ptr<sim::CameraRenderer> xml_renderer;
  std::vector<int> xml_ids;
  if (xml) {
    char error[1000] = "";
    xml_model.reset(mj_loadXML(model_source.c_str(), nullptr, error, sizeof(error)));
    if (!xml_model) throw FormatError(fmt::format("{}: {}", model_source, error));
    xml_data.reset(mj_makeData(xml_model.get()));
    sim::prepare_offscreen(xml_model.get(), width, height, 0);
    xml_renderer = std::make_unique<sim::CameraRenderer>(
        xml_model.get(), sim::RenderOptions{.width = width, .height = height});
    for (const std::string& c : cameras)
      xml_ids.push_back(sim::require_id(xml_model.get(), mjOBJ_CAMERA, c, model_source));
  }
  const std::vector<Episode> eps = read_episodes(root, seeds);
  mjModel* m = xml ? xml_model.get() : const_cast<mjModel*>(env->model());
  mjData* d = xml ? xml_data.get() : env->mutable_data();
  double seconds = 0;
  int64_t images = 0;
  Array frame;
  for (const Episode& e : eps) {
    restore_model_fields(e.dir, m);
    const int64_t n = e.states.dim(0), nstate = e.states.dim(1);
    std::vector<int64_t> index;
    std::vector<std::vector<uint8_t>> dumps(cameras.size());
    for (int64_t t = 0; t < n; ++t) {
      mj_setState(m, d, e.states.span<double>().data() + t * nstate, kStateSig);
      mj_forward(m, d);
      const bool dump = t % dump_every == 0;
      if (dump) index.push_back(t);
      for (size_t c = 0; c < cameras.size(); ++c) {
        const double t0 = now_s();
        if (xml)
          xml_renderer->render(d, xml_ids[c], &frame);
        else
          env->render(cameras[c], &frame);
        seconds += now_s() - t0;
        ++images;
        if (dump) {
          const auto* px = static_cast<const uint8_t*>(frame.raw());
          dumps[c].insert(dumps[c].end(), px, px + frame.nbytes());
        }
      }
    }
    for (size_t c = 0; c < cameras.size(); ++c) {
      std::string name = cameras[c];
      std::replace(name.begin(), name.end(), '/', '_');
      io::write_npy(e.dir / fmt::format("render_{}{}.npy", xml ? "xml_" : "", name),
                    Array::from_vector(dumps[c], {static_cast<int64_t>(index.size()), height, width, 3}));
    }
    io::write_npy(e.dir / "render_index.npy",
                  Array::from_vector(index, {static_cast<int64_t>(index.size())}));
  }
  ordered_json j;
  j["images"] = images;
  j["seconds"] = seconds;
  j["ms_per_image"] = 1000.0 * seconds / static_cast<double>(images);
  j["model"] = xml ? "mjcf" : "task";
  j["lp_num_threads"] = std::getenv("LP_NUM_THREADS") ? std::getenv("LP_NUM_THREADS") : "unset";
  std::printf("%s\n", j.dump().c_str());
  return 0;
}

int encode(const std::string& frames_path, const std::string& out, const std::string& codec, int crf,
           const std::string& preset, int repeats) {
  const Array frames = io::read_npy(frames_path);
  io::VideoEncoderOptions o;
  o.codec = codec == "h264" ? io::VideoCodec::kH264 : io::VideoCodec::kAv1;
  o.crf = crf;
  o.fps = 20;
  o.num_threads = 1;                           // as the datagen workers
  if (preset != "default") o.preset = preset;  // the datagen sets none: the encoder's default
  ordered_json j;
  j["frames"] = frames.dim(0);
  j["preset"] = preset;
  j["seconds"] = ordered_json::array();
  for (int r = 0; r < repeats; ++r) {
    const double t0 = now_s();
    j["encoder"] = io::encode_video(out, frames, o);
    j["seconds"].push_back(now_s() - t0);
  }
  std::printf("%s\n", j.dump().c_str());
  return 0;
}

std::vector<uint64_t> parse_seeds(int argc, char** argv, int first) {
  std::vector<uint64_t> seeds;
  for (int i = first; i < argc; ++i) seeds.push_back(std::stoull(argv[i]));
  if (seeds.empty()) throw InvalidArgument("at least one seed");
  return seeds;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    const std::string mode = argc > 1 ? argv[1] : "";
    if (mode == "episodes" && argc >= 8) {
      const std::string cams = argv[6];
      return episodes(argv[2], argv[3], std::stoi(argv[4]), std::stoi(argv[5]),
                      cams == "-" ? std::vector<std::string>{} : split(cams, ','),
                      parse_seeds(argc, argv, 7));
    }
    if (mode == "physics" && argc >= 7)
      return physics(argv[2], argv[3], argv[4], std::stoi(argv[5]), parse_seeds(argc, argv, 6));
    if (mode == "render" && argc >= 10)
      return render(argv[2], argv[3], std::stoi(argv[4]), std::stoi(argv[5]), std::stoi(argv[6]),
                    split(argv[7], ','), argv[8], parse_seeds(argc, argv, 9));
    if (mode == "encode" && argc == 8)
      return encode(argv[2], argv[3], argv[4], std::stoi(argv[5]), argv[6], std::stoi(argv[7]));
    std::fprintf(stderr, "usage: see the comment at the top of bench/sim/sim_physics_bench.cc\n");
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "sim_physics_bench: %s\n", e.what());
    return 1;
  }
}
