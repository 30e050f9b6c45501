// Random-access training-sample throughput from a LeRobot dataset (driven by
// bench/data/lerobot_sample_bench.py, which runs the Python baseline on the same samples).
//
//   lerobot_sample_bench write ROOT {v2.1|v3.0} EPISODES LENGTH SIZE
//     records a synthetic dataset: observation.state / action float32[14], two AV1 cameras
//     SIZE x SIZE (LeRobot's encoder defaults).
//   lerobot_sample_bench read ROOT QUERIES HORIZON {cached|reopen} [DUMP.raw]
//     QUERIES: a file with one global frame index per line. Per sample: state at t, the action
//     window t .. t+HORIZON-1 (clamped to the episode), both cameras at t.
//     cached: LeRobotDataset's defaults (max_open_videos 64 > the files of the bench dataset: a
//             camera file is opened on its first sample, inside the timed run, then kept open).
//     reopen: max_open_videos 1: the two cameras evict each other, so every camera decode opens a
//             decoder (and closes the other one), inside the timed calls — LeRobot's
//             open-per-query behaviour.
//     Both: the dataset is opened (metadata) before timing; episode tables load lazily on first
//     use, inside the timed run, and stay cached (max_cached_episodes 64 > the bench's episodes).
//     Timed: only the two LeRobotDataset::frames calls per sample, summed. Outside the timed
//     region: a digest per returned array and, with DUMP.raw, its bytes (state, action, top,
//     wrist per sample, in query order; written after the run).
//     Prints JSON {"seconds", "samples", "digests": [[state, action, top, wrist] per sample]};
//     digest = sum over the array's bytes b_i of (i + 1) * b_i, mod 2^64 (reproducible in numpy).
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "fluxvla/core/error.h"
#include "fluxvla/core/timing.h"
#include "fluxvla/data/lerobot/dataset.h"
#include "fluxvla/data/lerobot/writer.h"

using namespace fluxvla;
using namespace fluxvla::data::lerobot;

namespace {

int write(const std::string& root, const std::string& version, int episodes, int length, int size) {
  LeRobotWriterOptions options;
  options.version = version == "v2.1" ? FormatVersion::kV21 : FormatVersion::kV30;
  std::vector<FeatureSpec> features(4);
  features[0].key = "observation.state";
  features[0].dtype = "float32";
  features[0].shape = {14};
  features[1] = features[0];
  features[1].key = "action";
  for (int c = 0; c < 2; ++c) {
    features[2 + c].key = c == 0 ? "observation.images.top" : "observation.images.wrist";
    features[2 + c].dtype = "video";
    features[2 + c].shape = {size, size, 3};
  }
  auto writer = LeRobotDatasetWriter::create(root, features, options);
  for (int e = 0; e < episodes; ++e) {
    for (int i = 0; i < length; ++i) {
      Sample s;
      std::vector<float> v(14);
      for (int d = 0; d < 14; ++d) v[d] = static_cast<float>(e) + 0.01f * static_cast<float>(i + d);
      s.set("observation.state", Array::from_vector(v, {14}));
      s.set("action", Array::from_vector(v, {14}));
      for (int c = 0; c < 2; ++c) {
        Array img = Array::zeros(DType::kUInt8, {size, size, 3});
        auto px = img.mutable_span<uint8_t>();
        for (int y = 0; y < size; ++y) {
          for (int x = 0; x < size; ++x) {
            uint8_t* p = px.data() + (y * size + x) * 3;
            p[0] = static_cast<uint8_t>((x + 2 * i) % 256);
            p[1] = static_cast<uint8_t>((y + 3 * e) % 256);
            p[2] = static_cast<uint8_t>((x + y + 40 * c) % 256);
          }
        }
        s.set(c == 0 ? "observation.images.top" : "observation.images.wrist", img);
      }
      s.set("task", std::string("pick"));
      writer->add_frame(s);
    }
    writer->save_episode();
  }
  return 0;
}

uint64_t digest(const Array& a) {
  const auto* bytes = static_cast<const uint8_t*>(a.raw());
  uint64_t sum = 0;
  for (size_t i = 0; i < a.nbytes(); ++i) sum += static_cast<uint64_t>(i + 1) * bytes[i];
  return sum;
}

int read(const std::string& root, const std::string& queries_file, int horizon, const std::string& mode,
         const std::string& dump_path) {
  if (mode != "cached" && mode != "reopen") throw InvalidArgument("read: MODE must be cached or reopen");
  std::ifstream in(queries_file);
  std::vector<int64_t> queries;
  for (int64_t q; in >> q;) queries.push_back(q);
  LeRobotDatasetOptions options;
  if (mode == "reopen") options.max_open_videos = 1;
  auto ds = LeRobotDataset::open(root, options);
  const std::vector<std::string> obs = {"observation.state", "observation.images.top",
                                        "observation.images.wrist"};
  const std::vector<std::string> act = {"action"};
  const char* keys[4] = {"observation.state", "action", "observation.images.top", "observation.images.wrist"};
  nlohmann::json digests = nlohmann::json::array();
  std::vector<uint8_t> dump;
  double seconds = 0;
  for (const int64_t q : queries) {
    Stopwatch watch;
    int64_t frame = 0;
    const Episode& e = ds->index().episode_of_frame(q, &frame);
    const int64_t t[1] = {frame};
    const Sample o = ds->frames(e.episode_index, t, obs);
    std::vector<int64_t> window(horizon);
    for (int h = 0; h < horizon; ++h) window[h] = std::min<int64_t>(frame + h, e.length - 1);
    const Sample a = ds->frames(e.episode_index, window, act);
    seconds += watch.elapsed_s();
    nlohmann::json d = nlohmann::json::array();
    for (const char* k : keys) {
      const Array& x = std::string(k) == "action" ? a.array(k) : o.array(k);
      d.push_back(digest(x));
      if (!dump_path.empty()) {
        const auto* bytes = static_cast<const uint8_t*>(x.raw());
        dump.insert(dump.end(), bytes, bytes + x.nbytes());
      }
    }
    digests.push_back(std::move(d));
  }
  if (!dump_path.empty()) {
    std::ofstream f(dump_path, std::ios::binary);
    f.write(reinterpret_cast<const char*>(dump.data()), static_cast<std::streamsize>(dump.size()));
    if (!f) throw IoError("cannot write '" + dump_path + "'");
  }
  nlohmann::json out = {{"seconds", seconds},
                        {"samples", queries.size()},
                        {"mode", mode},
                        {"max_open_videos", options.max_open_videos},
                        {"decoder_threads", io::VideoDecoderOptions{}.num_threads},
                        {"digests", std::move(digests)}};
  std::printf("%s\n", out.dump().c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    const std::string mode = argc > 1 ? argv[1] : "";
    if (mode == "write" && argc == 7)
      return write(argv[2], argv[3], std::atoi(argv[4]), std::atoi(argv[5]), std::atoi(argv[6]));
    if (mode == "read" && (argc == 6 || argc == 7))
      return read(argv[2], argv[3], std::atoi(argv[4]), argv[5], argc == 7 ? argv[6] : "");
    std::fprintf(stderr,
                 "usage: lerobot_sample_bench write ROOT VERSION EPISODES LENGTH SIZE\n"
                 "       lerobot_sample_bench read ROOT QUERIES HORIZON {cached|reopen} [DUMP.raw]\n");
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lerobot_sample_bench: %s\n", e.what());
    return 1;
  }
}
