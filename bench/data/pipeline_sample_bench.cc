// pipeline_sample_bench: samples per second of an experiment's data pipeline (the loop of
// `fluxvla data bench`: the same library calls, one worker count per process), keeping what the
// timed batches contained so bench/data/pipeline_bench.py can compare them with its Python
// baseline.
//
//   pipeline_sample_bench CONFIG WORKERS BATCHES DUMP|- [path=value ...]
//     CONFIG with the overrides applied (as `--set`); loader.num_workers = WORKERS. Built before
//     timing: the dataset's metadata, the statistics, the transforms (the tokenizer), the loader.
//     One warm-up batch (opens readers and decoders), then BATCHES batches, and after each one,
//     on the calling thread: a digest of every array and string list of the batch and, with DUMP
//     (a path prefix), the batch's bytes appended to a buffer reserved before the run (written
//     after it as DUMP.raw, with its layout as DUMP.json:
//     {"batches": [{"key": {"dtype", "shape", "offset", "nbytes"} | [strings]}]}).
//     Timed, two clocks:
//       "next_seconds": the loader's next() calls only, summed;
//       "loop_seconds": the whole loop, digests (and dump copies) included.
//     "seconds" (what the benchmark reports) is next_seconds for WORKERS 0 (nothing runs while
//     the caller digests, so the digest costs nothing that is timed) and loop_seconds for
//     WORKERS >= 1 (loader threads keep preparing batches while the caller digests, so summing
//     next() alone would hide up to the digest's share of each batch; the whole loop is at worst
//     pessimistic: on 2 cores the digest competes with 2 loader threads).
//   Prints JSON {"workers", "batches", "batch_size", "seconds", "next_seconds", "loop_seconds",
//     "samples_per_s", "digest_seconds", "decoder_threads", "max_open_videos", "warmup_index": [...],
//     "index": [[...] per batch], "digests": [{key: digest} per batch]}.
//   digest: 8-byte little-endian words w_i of the bytes (the last one zero-padded),
//   sum of (i + 1) * w_i mod 2^64, xor the byte count; string lists: the same over the strings
//   joined by '\n'. Only compared between runs of this tool (the Python side compares the dump).
// Like main() of the CLI, keeps freed sample buffers on the heap (mallopt), so the numbers are the
// CLI's.
#include <malloc.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "fluxvla/core/config_loader.h"
#include "fluxvla/core/error.h"
#include "fluxvla/core/registry.h"
#include "fluxvla/core/timing.h"
#include "fluxvla/data/data.h"
#include "fluxvla/data/lerobot/dataset.h"
#include "fluxvla/data/pipeline/data_config.h"
#include "fluxvla/io/video_decoder.h"

using namespace fluxvla;

namespace {

uint64_t digest(const uint8_t* bytes, size_t n) {
  uint64_t sum = 0, w = 0;
  size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    uint64_t x;
    std::memcpy(&x, bytes + i, 8);
    sum += ++w * x;
  }
  if (i < n) {
    uint64_t x = 0;
    std::memcpy(&x, bytes + i, n - i);
    sum += ++w * x;
  }
  return sum ^ static_cast<uint64_t>(n);
}

std::string joined(const std::vector<std::string>& strings) {
  std::string out;
  for (size_t i = 0; i < strings.size(); ++i) out += (i ? "\n" : "") + strings[i];
  return out;
}

std::vector<int64_t> batch_index(const Sample& batch) {
  const Array& a = batch.array("index");
  std::vector<int64_t> out;
  for (int64_t i = 0; i < a.numel(); ++i) out.push_back(static_cast<int64_t>(a.value_as_double(i)));
  return out;
}

int run(int argc, char** argv) {
  if (argc < 5) {
    std::fprintf(stderr, "usage: pipeline_sample_bench CONFIG WORKERS BATCHES DUMP|- [path=value ...]\n");
    return 2;
  }
  const std::string config = argv[1], dump_prefix = std::string(argv[4]) == "-" ? "" : argv[4];
  const int64_t workers = std::atoll(argv[2]), batches = std::atoll(argv[3]);
  ConfigLoadOptions options;
  for (int i = 5; i < argc; ++i) options.overrides.emplace_back(argv[i]);
  const ConfigValue root = load_config(config, options);
  const ConfigValue* section = root.find("data");
  if (section == nullptr) throw ConfigError(config + ": no `data` section");
  Registry registry;
  register_data(registry);
  data::DataPipeline p = data::build_data_pipeline(registry, *section, "data");
  p.options.loader.num_workers = workers;
  auto loader = p.make_loader();
  const Sample warmup = loader->next();  // opens readers and decoders
  const std::vector<int64_t> warmup_index = batch_index(warmup);

  nlohmann::json index = nlohmann::json::array(), digests = nlohmann::json::array();
  nlohmann::json layout = nlohmann::json::array();
  std::vector<uint8_t> dump;
  if (!dump_prefix.empty()) {
    // One allocation before timing (large enough to be mapped apart from the pipeline's heap).
    size_t batch_bytes = 0;
    for (const auto& [key, value] : warmup) {
      if (const auto* a = std::get_if<Array>(&value)) batch_bytes += a->nbytes();
    }
    dump.reserve(batch_bytes * static_cast<size_t>(batches));
  }
  double next_seconds = 0, digest_seconds = 0;
  Stopwatch loop_watch;
  for (int64_t b = 0; b < batches; ++b) {
    Stopwatch watch;
    const Sample batch = loader->next();
    next_seconds += watch.elapsed_s();
    Stopwatch digest_watch;
    nlohmann::json d = nlohmann::json::object(), l = nlohmann::json::object();
    for (const auto& [key, value] : batch) {
      if (const auto* a = std::get_if<Array>(&value)) {
        const auto* bytes = static_cast<const uint8_t*>(a->raw());
        d[key] = digest(bytes, a->nbytes());
        if (!dump_prefix.empty()) {
          l[key] = {{"dtype", dtype_name(a->dtype())},
                    {"shape", a->shape()},
                    {"offset", dump.size()},
                    {"nbytes", a->nbytes()}};
          dump.insert(dump.end(), bytes, bytes + a->nbytes());
        }
      } else if (const auto* s = std::get_if<std::vector<std::string>>(&value)) {
        const std::string j = joined(*s);
        d[key] = digest(reinterpret_cast<const uint8_t*>(j.data()), j.size());
        if (!dump_prefix.empty()) l[key] = *s;
      }
    }
    index.push_back(batch_index(batch));
    digests.push_back(std::move(d));
    if (!dump_prefix.empty()) layout.push_back(std::move(l));
    digest_seconds += digest_watch.elapsed_s();
  }
  const double loop_seconds = loop_watch.elapsed_s();
  const double seconds = workers == 0 ? next_seconds : loop_seconds;
  if (!dump_prefix.empty()) {
    std::ofstream raw(dump_prefix + ".raw", std::ios::binary);
    raw.write(reinterpret_cast<const char*>(dump.data()), static_cast<std::streamsize>(dump.size()));
    std::ofstream meta(dump_prefix + ".json");
    meta << nlohmann::json{{"batches", layout}}.dump() << "\n";
    if (!raw || !meta) throw IoError("cannot write '" + dump_prefix + ".raw/.json'");
  }
  const int64_t batch_size = p.options.loader.batch_size;
  nlohmann::json out = {{"workers", workers},
                        {"batches", batches},
                        {"batch_size", batch_size},
                        {"seconds", seconds},
                        {"next_seconds", next_seconds},
                        {"loop_seconds", loop_seconds},
                        {"samples_per_s", static_cast<double>(batches * batch_size) / seconds},
                        {"digest_seconds", digest_seconds},
                        // LeRobotSource's readers: LeRobotDatasetOptions / VideoDecoderOptions defaults.
                        {"decoder_threads", io::VideoDecoderOptions{}.num_threads},
                        {"max_open_videos", data::lerobot::LeRobotDatasetOptions{}.max_open_videos},
                        {"warmup_index", warmup_index},
                        {"index", std::move(index)},
                        {"digests", std::move(digests)}};
  std::printf("%s\n", out.dump().c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  // As apps/fluxvla/main.cc: keep large sample buffers on the heap and freed memory in the process.
  mallopt(M_MMAP_THRESHOLD, 64 << 20);
  mallopt(M_TRIM_THRESHOLD, 512 << 20);
  try {
    return run(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "pipeline_sample_bench: %s\n", e.what());
    return 1;
  }
}
