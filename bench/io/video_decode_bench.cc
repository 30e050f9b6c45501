// video_decode_bench: serves a list of frame queries (as a LeRobot data loader issues them) with
// fluxvla::io::VideoDecoder and prints timings as JSON. bench/io/video_bench.py writes the query
// file, runs this and PyAV on the same queries (alternating the two), and reports the ratios.
//
//   video_decode_bench QUERIES.txt MODE THREADS REPEATS [DUMP.raw]
//     QUERIES.txt: "files N", N lines of paths, "queries M", M lines "FILE_INDEX K t1 ... tK"
//     MODE: cached  (a VideoDecoderCache with capacity = number of files, created empty at the
//                    start of each timed run: a file is opened on its first query inside the run
//                    (counted), then stays open; closing at the end is not timed)
//           reopen  (a new VideoDecoder per query, opened and closed inside the timed region, as
//                    LeRobot's pyav backend opens and closes a container per query)
//     THREADS: decoder threads (1 = single-threaded; 0 = FFmpeg's choice)
//     DUMP.raw: the decoded RGB bytes of every query of the first run, concatenated in query order
//               (written after the run; video_bench.py compares them with PyAV's pixels).
// Timed: only the decoder calls (get/open + decode_at [+ close]), summed over the queries; the
// digest of each output is computed outside the timed region.
// Output: {"mode", "threads", "queries", "frames", "seconds_runs" (one per repeat), "seconds"
//          (median), "fps" (frames / median), "digests" (per query, of the first run),
//          "digests_equal_across_runs", "seeks", "frames_decoded" (first run)}
// digest of an output = sum over its bytes b_i of (i + 1) * b_i, mod 2^64 (i from 0 within the
// query's [K, H, W, 3] array): position-sensitive, cheap, and reproducible in numpy.
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <span>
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

uint64_t digest(std::span<const uint8_t> bytes) {
  uint64_t sum = 0;
  for (size_t i = 0; i < bytes.size(); ++i) sum += static_cast<uint64_t>(i + 1) * bytes[i];
  return sum;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 5 && argc != 6) {
    std::fprintf(stderr, "usage: video_decode_bench QUERIES.txt cached|reopen THREADS REPEATS [DUMP.raw]\n");
    return 2;
  }
  try {
    std::vector<std::string> files;
    std::vector<Query> queries;
    read_queries(argv[1], &files, &queries);
    const std::string mode = argv[2];
    if (mode != "cached" && mode != "reopen") throw fluxvla::InvalidArgument("MODE must be cached or reopen");
    fluxvla::io::VideoDecoderOptions options;
    options.num_threads = std::stoi(argv[3]);
    const int repeats = std::max(1, std::stoi(argv[4]));
    const std::string dump_path = argc == 6 ? argv[5] : "";
    std::vector<double> seconds_runs;
    std::vector<uint64_t> first_digests;
    std::vector<uint8_t> dump;
    bool digests_equal = true;
    int64_t frames = 0, seeks = 0, decoded = 0;
    for (int r = 0; r < repeats; ++r) {
      int64_t run_frames = 0, run_seeks = 0, run_decoded = 0;
      double seconds = 0;
      std::vector<uint64_t> digests;
      digests.reserve(queries.size());
      fluxvla::io::VideoDecoderCache cache(files.size(), options);
      for (const Query& q : queries) {
        fluxvla::Array out;
        fluxvla::Stopwatch watch;
        if (mode == "cached") {
          out = cache.get(files[q.file]).decode_at(q.timestamps);
          seconds += watch.elapsed_s();
        } else {
          {
            fluxvla::io::VideoDecoder d(files[q.file], options);
            out = d.decode_at(q.timestamps);
            run_seeks += d.stats().seeks;
            run_decoded += d.stats().frames_decoded;
          }  // closed inside the timed region
          seconds += watch.elapsed_s();
        }
        const auto px = out.span<uint8_t>();
        digests.push_back(digest(px));
        if (r == 0 && !dump_path.empty()) dump.insert(dump.end(), px.begin(), px.end());
        run_frames += out.dim(0);
      }
      if (mode == "cached") {
        for (const auto& f : files) {
          run_seeks += cache.get(f).stats().seeks;
          run_decoded += cache.get(f).stats().frames_decoded;
        }
      }
      seconds_runs.push_back(seconds);
      if (r == 0) {
        first_digests = digests;
        frames = run_frames;
        seeks = run_seeks;
        decoded = run_decoded;
      } else {
        digests_equal = digests_equal && digests == first_digests;
      }
    }
    if (!dump_path.empty()) {
      std::ofstream f(dump_path, std::ios::binary);
      f.write(reinterpret_cast<const char*>(dump.data()), static_cast<std::streamsize>(dump.size()));
      if (!f) throw fluxvla::IoError("cannot write '" + dump_path + "'");
    }
    std::vector<double> sorted = seconds_runs;
    std::sort(sorted.begin(), sorted.end());
    const size_t n = sorted.size();
    const double median = n % 2 ? sorted[n / 2] : 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]);
    nlohmann::json out = {{"mode", mode},
                          {"threads", options.num_threads},
                          {"queries", queries.size()},
                          {"frames", frames},
                          {"seconds_runs", seconds_runs},
                          {"seconds", median},
                          {"fps", static_cast<double>(frames) / median},
                          {"digests", first_digests},
                          {"digests_equal_across_runs", digests_equal},
                          {"seeks", seeks},
                          {"frames_decoded", decoded}};
    std::printf("%s\n", out.dump().c_str());
  } catch (const fluxvla::Error& e) {
    std::fprintf(stderr, "video_decode_bench: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
