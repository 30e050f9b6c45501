// Test tool: records a deterministic synthetic LeRobot dataset with LeRobotDatasetWriter so the
// Python reference tests can check it against the format spec (and LeRobot's own loader when
// installed).
//
// usage: lerobot_write_tool ROOT {v2.1|v3.0} [EPISODES] [CODEC av1|h264] [image]
// Features: observation.state float32[6], action float32[6], observation.images.top video
// [64, 96, 3], plus the defaults. Episode e has 10 + 3 e frames; state[i][d] = e * 100 + i + d / 10,
// action = -state; frame i of the video shows a marker 10 + 20 * (i % 12) in its top-left block.
// With "image": an image (PNG) feature observation.images.side [32, 48, 3], pixel (y, x) of
// global frame g = ((x + g) % 256, (y * 2) % 256, g % 256).
#include <cstdio>
#include <cstdlib>
#include <string>

#include "fluxvla/core/error.h"
#include "fluxvla/data/lerobot/writer.h"

using namespace fluxvla;
using namespace fluxvla::data::lerobot;

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: lerobot_write_tool ROOT {v2.1|v3.0} [EPISODES] [av1|h264]\n");
    return 2;
  }
  try {
    LeRobotWriterOptions options;
    options.version = std::string(argv[2]) == "v2.1" ? FormatVersion::kV21 : FormatVersion::kV30;
    options.robot_type = "synthetic";
    if (argc > 4 && std::string(argv[4]) == "h264") options.video.codec = io::VideoCodec::kH264;
    const int episodes = argc > 3 ? std::atoi(argv[3]) : 3;
    std::vector<FeatureSpec> features(3);
    features[0].key = "observation.state";
    features[0].dtype = "float32";
    features[0].shape = {6};
    features[0].names = {"j0", "j1", "j2", "j3", "j4", "j5"};
    features[1] = features[0];
    features[1].key = "action";
    features[2].key = "observation.images.top";
    features[2].dtype = "video";
    features[2].shape = {64, 96, 3};
    const bool with_image = argc > 5 && std::string(argv[5]) == "image";
    if (with_image) {
      FeatureSpec side;
      side.key = "observation.images.side";
      side.dtype = "image";
      side.shape = {32, 48, 3};
      features.push_back(side);
    }
    auto writer = LeRobotDatasetWriter::create(argv[1], features, options);
    int64_t global = 0;
    for (int e = 0; e < episodes; ++e) {
      const int n = 10 + 3 * e;
      for (int i = 0; i < n; ++i, ++global) {
        Sample s;
        std::vector<float> state(6), action(6);
        for (int d = 0; d < 6; ++d) {
          state[d] = static_cast<float>(e * 100 + i) + static_cast<float>(d) / 10.0f;
          action[d] = -state[d];
        }
        s.set("observation.state", Array::from_vector(state, {6}));
        s.set("action", Array::from_vector(action, {6}));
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
        s.set("observation.images.top", img);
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
        s.set("task", std::string(e % 2 ? "place the cube" : "pick the cube"));
        writer->add_frame(s);
      }
      writer->save_episode();
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lerobot_write_tool: %s\n", e.what());
    return 1;
  }
  return 0;
}
