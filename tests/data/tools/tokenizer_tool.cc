// Test tool: drives the tokenizers for the Python reference tests (tests/interop/test_tokenizers.py).
//
// usage:
//   tokenizer_tool encode TYPE PATH TEXTS.jsonl [--bos] [--eos]
//       TYPE is a registry type (SentencePiece, ByteLevelBPE), built through the registry from
//       {type: TYPE, model_path|tokenizer_path: PATH}. TEXTS.jsonl holds one JSON string per line.
//       Prints one JSON line per text: {"ids": [...], "decoded": "..."}; a text that throws prints
//       {"error": "..."}.
//   tokenizer_tool decode TYPE PATH IDS.jsonl
//       IDS.jsonl holds one JSON list of ids per line; prints {"decoded": "..."} or {"error": "..."}.
//   tokenizer_tool info TYPE PATH
//       Prints {"vocab_size", "bos_id", "eos_id", "pad_id", "assets"}.
//   tokenizer_tool bench TYPE PATH TEXTS.jsonl REPEATS
//       Encodes every text REPEATS times (after loading, single thread); prints
//       {"seconds_per_pass", "num_texts", "num_ids"} (bench/data/tokenizer_bench.py).
//   tokenizer_tool action-bins VOCAB_SIZE NUM_BINS {openvla|uniform} VALUES.json
//       VALUES.json is a JSON list of float32 values; prints {"ids": [...], "values": [...]}.
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "fluxvla/core/error.h"
#include "fluxvla/core/registry.h"
#include "fluxvla/data/tokenizers/action_bins.h"
#include "fluxvla/data/tokenizers/tokenizer.h"
#include "fluxvla/data/tokenizers/tokenizers.h"

using namespace fluxvla;
using json = nlohmann::json;

namespace {

std::unique_ptr<data::Tokenizer> build(const Registry& registry, const std::string& type,
                                       const std::string& path) {
  ConfigValue config = ConfigValue::map();
  config.set("type", ConfigValue::string(type));
  config.set(type == "SentencePiece" ? "model_path" : "tokenizer_path", ConfigValue::string(path));
  return registry.build<data::Tokenizer>(config, "tokenizer");
}

std::vector<json> read_lines(const std::string& file) {
  std::ifstream in(file);
  if (!in) throw IoError(file + ": cannot open file");
  std::vector<json> out;
  std::string line;
  while (std::getline(in, line)) {
    if (!line.empty()) out.push_back(json::parse(line));
  }
  return out;
}

json optional_id(std::optional<int64_t> id) { return id ? json(*id) : json(nullptr); }

int run(int argc, char** argv) {
  const std::string cmd = argc > 1 ? argv[1] : "";
  if (cmd == "action-bins" && argc == 6) {
    data::ActionBinOptions options;
    options.num_bins = std::stoll(argv[3]);
    options.convention = std::string(argv[4]) == "uniform" ? data::ActionBinConvention::kUniform
                                                           : data::ActionBinConvention::kOpenVla;
    const data::ActionBinTokenizer bins(options, std::stoll(argv[2]));
    std::ifstream in(argv[5]);
    const std::vector<float> values = json::parse(in).get<std::vector<float>>();
    const std::vector<int64_t> ids = bins.encode(values);
    const std::vector<float> decoded = bins.decode(ids);
    std::cout << json{{"ids", ids}, {"values", decoded}}.dump() << "\n";
    return 0;
  }
  if ((cmd != "encode" && cmd != "decode" && cmd != "info" && cmd != "bench") || argc < 4) {
    std::fprintf(stderr,
                 "usage: tokenizer_tool {encode|decode} TYPE PATH FILE.jsonl [--bos] [--eos]\n"
                 "       tokenizer_tool info TYPE PATH\n"
                 "       tokenizer_tool action-bins VOCAB_SIZE NUM_BINS {openvla|uniform} VALUES.json\n");
    return 2;
  }
  Registry registry;
  data::register_tokenizers(registry);
  const auto tokenizer = build(registry, argv[2], argv[3]);
  if (cmd == "info") {
    json assets = json::array();
    for (const auto& p : tokenizer->asset_files()) assets.push_back(p.string());
    std::cout << json{{"vocab_size", tokenizer->vocab_size()},
                      {"bos_id", optional_id(tokenizer->bos_id())},
                      {"eos_id", optional_id(tokenizer->eos_id())},
                      {"pad_id", optional_id(tokenizer->pad_id())},
                      {"assets", assets}}
                     .dump()
              << "\n";
    return 0;
  }
  if (argc < 5) throw InvalidArgument("missing FILE.jsonl");
  if (cmd == "bench") {
    std::vector<std::string> texts;
    for (const json& item : read_lines(argv[4])) texts.push_back(item.get<std::string>());
    const int repeats = argc > 5 ? std::stoi(argv[5]) : 10;
    size_t num_ids = 0;
    const auto start = std::chrono::steady_clock::now();
    for (int r = 0; r < repeats; ++r) {
      for (const std::string& t : texts) num_ids += tokenizer->encode(t).size();
    }
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::cout << json{{"seconds_per_pass", seconds / repeats},
                      {"num_texts", texts.size()},
                      {"num_ids", num_ids / static_cast<size_t>(repeats)}}
                     .dump()
              << "\n";
    return 0;
  }
  bool bos = false, eos = false;
  for (int i = 5; i < argc; ++i) {
    bos |= std::string(argv[i]) == "--bos";
    eos |= std::string(argv[i]) == "--eos";
  }
  for (const json& item : read_lines(argv[4])) {
    json out;
    try {
      if (cmd == "encode") {
        const std::vector<int64_t> ids = tokenizer->encode(item.get<std::string>(), bos, eos);
        out = {{"ids", ids}, {"decoded", tokenizer->decode(ids)}};
      } else {
        out = {{"decoded", tokenizer->decode(item.get<std::vector<int64_t>>())}};
      }
    } catch (const Error& e) {
      out = {{"error", e.what()}};
    }
    std::cout << out.dump() << "\n";
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "tokenizer_tool: %s\n", e.what());
    return 1;
  }
}
