// video_decode_bench: serves a list of frame queries (as a LeRobot data loader issues them) with
// fluxvla::io::VideoDecoder and prints timings as JSON. bench/io/video_bench.py writes the query
// file, runs this and PyAV on the same queries, and reports the ratios.
//
//   video_decode_bench QUERIES.txt MODE THREADS REPEATS
//     QUERIES.txt: "files N", N lines of paths, "queries M", M lines "FILE_INDEX K t1 ... tK"
//     MODE: cached  (VideoDecoderCache, capacity = number of files: decoders stay open)
//           reopen  (a new VideoDecoder per query, as LeRobot opens a reader per query)
//     THREADS: decoder threads (1 = single-threaded; 0 = FFmpeg's choice)
// Output: {"mode", "threads", "queries", "frames", "seconds" (best of REPEATS), "fps",
//          "checksum" (sum of every decoded byte, to check that PyAV returned the same pixels),
//          "seeks", "frames_decoded"}
#include <algorithm>
#include <cstdio>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "fluxvla/core/error.h"
#include "fluxvla/core/timing.h"
#include "fluxvla/io/video_decoder.h"
#include "fluxvla/io/video_decoder_cache.h"

namespace {

struct Query {
  size_t file = 0;
  std::vector<double> timestamps;
};

void read_queries(const std::string& path, std::vector<std::string>* files, std::vector<Query>* queries) {
  std::ifstream in(path);
  if (!in) throw fluxvla::IoError("cannot open '" + path + "'");
  std::string word;
  size_t n = 0;
  in >> word >> n;
  files->resize(n);
  for (auto& f : *files) in >> f;
  in >> word >> n;
  queries->resize(n);
  for (auto& q : *queries) {
    size_t k = 0;
    in >> q.file >> k;
    q.timestamps.resize(k);
    for (auto& t : q.timestamps) in >> t;
  }
  if (!in) throw fluxvla::FormatError(path + ": malformed query file");
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 5) {
    std::fprintf(stderr, "usage: video_decode_bench QUERIES.txt cached|reopen THREADS REPEATS\n");
    return 2;
  }
  try {
    std::vector<std::string> files;
    std::vector<Query> queries;
    read_queries(argv[1], &files, &queries);
    const std::string mode = argv[2];
    fluxvla::io::VideoDecoderOptions options;
    options.num_threads = std::stoi(argv[3]);
    const int repeats = std::max(1, std::stoi(argv[4]));
    double best = std::numeric_limits<double>::infinity();
    uint64_t checksum = 0;
    int64_t frames = 0, seeks = 0, decoded = 0;
    for (int r = 0; r < repeats; ++r) {
      checksum = 0;
      frames = seeks = decoded = 0;
      fluxvla::io::VideoDecoderCache cache(files.size(), options);
      fluxvla::Stopwatch watch;
      for (const Query& q : queries) {
        fluxvla::Array out;
        if (mode == "cached") {
          fluxvla::io::VideoDecoder& d = cache.get(files[q.file]);
          out = d.decode_at(q.timestamps);
        } else {
          fluxvla::io::VideoDecoder d(files[q.file], options);
          out = d.decode_at(q.timestamps);
          seeks += d.stats().seeks;
          decoded += d.stats().frames_decoded;
        }
        const auto px = out.span<uint8_t>();
        uint64_t sum = 0;
        for (const uint8_t v : px) sum += v;
        checksum += sum;
        frames += out.dim(0);
      }
      const double seconds = watch.elapsed_s();
      if (mode == "cached") {
        for (const auto& f : files) {
          seeks += cache.get(f).stats().seeks;
          decoded += cache.get(f).stats().frames_decoded;
        }
      }
      best = std::min(best, seconds);
    }
    nlohmann::json out = {{"mode", mode},
                          {"threads", options.num_threads},
                          {"queries", queries.size()},
                          {"frames", frames},
                          {"seconds", best},
                          {"fps", static_cast<double>(frames) / best},
                          {"checksum", checksum},
                          {"seeks", seeks},
                          {"frames_decoded", decoded}};
    std::printf("%s\n", out.dump().c_str());
  } catch (const fluxvla::Error& e) {
    std::fprintf(stderr, "video_decode_bench: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
