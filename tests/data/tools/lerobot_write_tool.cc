// Test tool: records a deterministic synthetic LeRobot dataset with LeRobotDatasetWriter so the
// Python reference tests can check it against the format spec (and LeRobot's own loader when
// installed).
//
// usage: lerobot_write_tool ROOT {v2.1|v3.0} [EPISODES] [CODEC av1|h264] [image] [OPTIONS]
// Features: observation.state float32[6], action float32[6], observation.images.top video
// [64, 96, 3], plus the defaults. Episode e has 10 + 3 e frames; state[i][d] = e * 100 + i + d / 10,
// action = -state; frame i of the video shows a marker 10 + 20 * (i % 12) in its top-left block.
// With "image": an image (PNG) feature observation.images.side [32, 48, 3], pixel (y, x) of
// global frame g = ((x + g) % 256, (y * 2) % 256, g % 256).
// OPTIONS (anywhere after ROOT and the version):
//   --data-mb=X / --video-mb=X   data_files_size_in_mb / video_files_size_in_mb
//   --chunks-size=N              files per chunk directory
//   --matrix                     adds observation.matrix float32 [2, 3]: value [r][c] of global
//                                frame g = g + r * 10 + c / 10
//   --crash-at=STEP@E            SIGKILLs itself when save_episode() of episode E reaches STEP
//                                (a test_step_hook name, e.g. data_published); exit status -9
//   --fail-at=STEP@E             throws from STEP once, checks the writer rolled back, retries
//   --state-dim=D --frames=N --no-video   (measurement) D-dim state / action, N frames per episode,
//                                no camera; prints each save_episode()'s wall time to stderr
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "fluxvla/core/error.h"
#include "fluxvla/data/lerobot/writer.h"

using namespace fluxvla;
using namespace fluxvla::data::lerobot;

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr,
                 "usage: lerobot_write_tool ROOT {v2.1|v3.0} [EPISODES] [av1|h264] [image] [--options]\n");
    return 2;
  }
  std::vector<std::string> positional;
  std::string crash_at, fail_at;
  bool with_matrix = false, with_video = true;
  int state_dim = 6, fixed_frames = 0;
  LeRobotWriterOptions options;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&](const char* prefix) -> const char* {
      return a.rfind(prefix, 0) == 0 ? a.c_str() + std::strlen(prefix) : nullptr;
    };
    if (const char* v = value("--data-mb=")) {
      options.data_files_size_in_mb = std::atof(v);
    } else if (const char* v2 = value("--video-mb=")) {
      options.video_files_size_in_mb = std::atof(v2);
    } else if (const char* v3 = value("--chunks-size=")) {
      options.chunks_size = std::atoll(v3);
    } else if (const char* v4 = value("--crash-at=")) {
      crash_at = v4;
    } else if (const char* v5 = value("--fail-at=")) {
      fail_at = v5;
    } else if (const char* v6 = value("--state-dim=")) {
      state_dim = std::atoi(v6);
    } else if (const char* v7 = value("--frames=")) {
      fixed_frames = std::atoi(v7);
    } else if (a == "--no-video") {
      with_video = false;
    } else if (a == "--matrix") {
      with_matrix = true;
    } else {
      positional.push_back(a);
    }
  }
  int current_episode = 0;
  bool failed_once = false;
  options.test_step_hook = [&](const std::string& step) {
    const std::string here = step + "@" + std::to_string(current_episode);
    if (here == crash_at) {
      std::fprintf(stderr, "lerobot_write_tool: SIGKILL at %s\n", here.c_str());
      std::fflush(stderr);
      std::raise(SIGKILL);
    }
    if (here == fail_at && !failed_once) {
      failed_once = true;
      throw IoError("lerobot_write_tool: injected failure at " + here);
    }
  };
  try {
    options.version = positional.at(1) == "v2.1" ? FormatVersion::kV21 : FormatVersion::kV30;
    options.robot_type = "synthetic";
    if (positional.size() > 3 && positional[3] == "h264") options.video.codec = io::VideoCodec::kH264;
    const int episodes = positional.size() > 2 ? std::atoi(positional[2].c_str()) : 3;
    std::vector<FeatureSpec> features(3);
    features[0].key = "observation.state";
    features[0].dtype = "float32";
    features[0].shape = {state_dim};
    if (state_dim == 6) features[0].names = {"j0", "j1", "j2", "j3", "j4", "j5"};
    features[1] = features[0];
    features[1].key = "action";
    features[2].key = "observation.images.top";
    features[2].dtype = "video";
    features[2].shape = {64, 96, 3};
    if (!with_video) features.pop_back();
    const bool with_image = positional.size() > 4 && positional[4] == "image";
    if (with_image) {
      FeatureSpec side;
      side.key = "observation.images.side";
      side.dtype = "image";
      side.shape = {32, 48, 3};
      features.push_back(side);
    }
    if (with_matrix) {
      FeatureSpec m;
      m.key = "observation.matrix";
      m.dtype = "float32";
      m.shape = {2, 3};
      features.push_back(m);
    }
    auto writer = LeRobotDatasetWriter::create(positional.at(0), features, options);
    int64_t global = 0;
    for (int e = 0; e < episodes; ++e) {
      current_episode = e;
      const int n = fixed_frames > 0 ? fixed_frames : 10 + 3 * e;
      for (int i = 0; i < n; ++i, ++global) {
        Sample s;
        std::vector<float> state(state_dim), action(state_dim);
        for (int d = 0; d < state_dim; ++d) {
          state[d] = static_cast<float>(e * 100 + i) + static_cast<float>(d) / 10.0f;
          action[d] = -state[d];
        }
        s.set("observation.state", Array::from_vector(state, {state_dim}));
        s.set("action", Array::from_vector(action, {state_dim}));
        Array img = Array::zeros(DType::kUInt8, {64, 96, 3});
        auto px = img.mutable_span<uint8_t>();
        for (int y = 0; y < 64; ++y) {
          for (int x = 0; x < 96; ++x) {
            uint8_t* p = px.data() + (y * 96 + x) * 3;
            p[0] = static_cast<uint8_t>(x * 255 / 96);
            p[1] = static_cast<uint8_t>(y * 255 / 64);
            p[2] = 128;
            if (y < 16 && x < 16) p[0] = p[1] = p[2] = static_cast<uint8_t>(10 + 20 * (global % 12));
          }
        }
        if (with_video) s.set("observation.images.top", img);
        if (with_image) {
          Array side = Array::zeros(DType::kUInt8, {32, 48, 3});
          auto q = side.mutable_span<uint8_t>();
          for (int y = 0; y < 32; ++y) {
            for (int x = 0; x < 48; ++x) {
              uint8_t* p = q.data() + (y * 48 + x) * 3;
              p[0] = static_cast<uint8_t>((x + global) % 256);
              p[1] = static_cast<uint8_t>((y * 2) % 256);
              p[2] = static_cast<uint8_t>(global % 256);
            }
          }
          s.set("observation.images.side", side);
        }
        if (with_matrix) {
          std::vector<float> m(6);
          for (int k = 0; k < 6; ++k)
            m[k] = static_cast<float>(global) + static_cast<float>(k / 3 * 10) +
                   static_cast<float>(k % 3) / 10.0f;
          s.set("observation.matrix", Array::from_vector(m, {2, 3}));
        }
        s.set("task", std::string(e % 2 ? "place the cube" : "pick the cube"));
        writer->add_frame(s);
      }
      const auto t0 = std::chrono::steady_clock::now();
      try {
        writer->save_episode();
      } catch (const IoError& err) {
        if (!failed_once || writer->num_episodes() != e || writer->episode_frames() == 0) throw;
        std::fprintf(stderr, "lerobot_write_tool: save failed (%s); retrying\n", err.what());
        writer->save_episode();  // the writer rolled back: the retry must produce the same dataset
      }
      if (fixed_frames > 0) {
        const double ms =
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
        std::fprintf(stderr, "save_episode %d: %.1f ms\n", e, ms);
      }
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lerobot_write_tool: %s\n", e.what());
    return 1;
  }
  return 0;
}
