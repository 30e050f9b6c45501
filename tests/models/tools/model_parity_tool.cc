// model_parity_tool: runs fluxvla::models blocks on weights and inputs written by
// tests/interop/test_models_parity.py (HF transformers reference) and writes the outputs as .npy.
//
//   model_parity_tool decoder CONFIG.json WEIGHTS INPUTS.safetensors OUT_DIR
//       HF Gemma / Llama / Qwen2 config (config.to_dict()), WEIGHTS = save_pretrained directory
//       (shards + index); inputs input_ids, attention_mask [B, L] int64.
//       Writes last_hidden_state.npy (one causal pass) and cached.npy (prefix of `cache_split`
//       positions through a KV cache, then the rest against it).
//       Optional config keys (tests/interop/test_models_parity.py, LoRA vs HF peft):
//         "mapping": {"prefix_rewrites": [[FROM, TO], ...], "patterns": [[FROM, TO], ...],
//                     "ignore": [PATTERN, ...]}: the NameMapping of load_weights (weights.h).
//         "lora": {"targets", "rank", "alpha"} (LoraOptions): apply_lora before loading, so the
//           checkpoint must hold <layer>.lora_A.weight / lora_B.weight (strict load); "weights":
//           a second checkpoint (the adapter) read and loaded together with WEIGHTS; "merge":
//           true additionally writes merged_state.safetensors (merge_lora_state_dict of the
//           adapted module's tensors), then merge_lora()s the model, writes merged.safetensors
//           (its tensors) and merged_last_hidden_state.npy (its causal pass).
//   model_parity_tool siglip_vision CONFIG.json WEIGHTS INPUTS.safetensors OUT_DIR
//       SiglipVisionConfig dict; WEIGHTS = SiglipVisionModel save_pretrained directory
//       ("vision_model." prefix rewritten, head ignored); input pixel_values [B, C, H, W].
//       Writes last_hidden_state.npy.
//   model_parity_tool time_embedding CONFIG.json - INPUTS.safetensors OUT_DIR
//       {"convention": "pi0" | "diffusers", "dim", ...}; input t [B]. Writes embedding.npy.
//   model_parity_tool state_dict WEIGHTS OUT.safetensors
//       read_state_dict(WEIGHTS) (any format it reads: torch.save files, directories, shards)
//       written unchanged with write_state_dict_safetensors; prints {"tensors": [names in order]}.
// Prints the load report as one JSON line. Exit status: 0 ok, 1 error (message on stderr), 2 usage.
#include <torch/torch.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>

#include "fluxvla/core/error.h"
#include "fluxvla/io/npy.h"
#include "fluxvla/io/safetensors.h"
#include "fluxvla/models/attention_mask.h"
#include "fluxvla/models/decoder.h"
#include "fluxvla/models/linear.h"
#include "fluxvla/models/tensor_convert.h"
#include "fluxvla/models/time_embedding.h"
#include "fluxvla/models/vision.h"
#include "fluxvla/models/weights.h"

namespace {

using namespace fluxvla;
using namespace fluxvla::models;
using json = nlohmann::json;

json read_json(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw IoError("cannot open '" + path + "'");
  return json::parse(in);
}

torch::Tensor input(const io::SafetensorsFile& file, const std::string& name) {
  return tensor_from_array(file.tensor(name)).clone();
}

void write(const std::filesystem::path& dir, const std::string& name, const torch::Tensor& t) {
  io::write_npy(dir / (name + ".npy"), array_from_tensor(t.contiguous()));
}

json report_json(const LoadReport& report) {
  return {{"loaded", report.loaded.size()},
          {"missing", report.missing},
          {"unexpected", report.unexpected},
          {"ignored", report.ignored.size()},
          {"converted", report.converted.size()}};
}

std::vector<NameRule> name_rules(const json& c, const char* key) {
  std::vector<NameRule> rules;
  for (const auto& r : c.value(key, json::array())) rules.push_back({r.at(0), r.at(1)});
  return rules;
}

NameMapping name_mapping(const json& c) {
  NameMapping m;
  m.prefix_rewrites = name_rules(c, "prefix_rewrites");
  m.patterns = name_rules(c, "patterns");
  m.ignore = c.value("ignore", std::vector<std::string>{});
  return m;
}

json run_decoder(const json& c, const std::string& weights, const io::SafetensorsFile& inputs,
                 const std::filesystem::path& out) {
  DecoderModelOptions o;
  o.apply_family(decoder_family_from_name(c.at("model_type").get<std::string>()));
  o.vocab_size = c.at("vocab_size");
  o.num_layers = c.at("num_hidden_layers");
  o.layer.hidden_size = c.at("hidden_size");
  o.layer.intermediate_size = c.at("intermediate_size");
  o.layer.num_heads = c.at("num_attention_heads");
  o.layer.num_kv_heads = c.value("num_key_value_heads", o.layer.num_heads);
  if (c.contains("head_dim") && c["head_dim"].is_number()) o.layer.head_dim = c["head_dim"];
  o.layer.rms_norm_eps = c.value("rms_norm_eps", 1e-6);
  o.layer.rope_theta = c.value("rope_theta", 10000.0);
  // Gemma reads hidden_activation only (HF ignores hidden_act there; null = gelu_pytorch_tanh).
  const char* act_key = c.at("model_type") == "gemma" ? "hidden_activation" : "hidden_act";
  if (c.contains(act_key) && c[act_key].is_string()) {
    o.layer.activation = activation_from_name(c[act_key].get<std::string>());
  }
  DecoderModel model(o);
  const json lora_config = c.value("lora", json::object());
  LoraOptions lora;
  lora.targets = lora_config.value("targets", std::vector<std::string>{});
  lora.rank = lora_config.value("rank", int64_t{0});
  lora.alpha = lora_config.value("alpha", lora.alpha);
  const auto adapted = apply_lora(*model, lora);
  StateDict state = read_state_dict(weights);
  if (lora_config.contains("weights")) {
    for (auto& named : read_state_dict(lora_config["weights"].get<std::string>())) state.push_back(named);
  }
  LoadOptions load;
  load.mapping = name_mapping(c.value("mapping", json::object()));
  const auto report = load_state_dict(*model, state, load, weights);
  torch::NoGradGuard no_grad;
  const auto ids = input(inputs, "input_ids");
  const auto padding = input(inputs, "attention_mask");
  const int64_t length = ids.size(1);
  const auto x = model->embed(ids);
  const auto causal = AttentionMaskOptions{AttentionPattern::kCausal};
  const auto full_mask = make_attention_mask(padding, 0, length, length, causal);
  write(out, "last_hidden_state", model->forward(x, full_mask));
  json result = report_json(report);
  result["adapted"] = adapted.size();
  const int64_t split = c.value("cache_split", length / 2);
  KVCache cache(o.num_layers);
  const auto prefix =
      model->forward(x.slice(1, 0, split),
                     make_attention_mask(padding.slice(1, 0, split), 0, split, split, causal), {}, &cache);
  const auto suffix = model->forward(
      x.slice(1, split, length), make_attention_mask(padding, 0, length, length - split, causal), {}, &cache);
  write(out, "cached", torch::cat({prefix, suffix}, 1));
  if (lora_config.value("merge", false)) {
    write_state_dict_safetensors(merge_lora_state_dict(module_state_dict(*model), lora.scale()),
                                 out / "merged_state.safetensors");
    result["merged"] = merge_lora(*model);
    save_safetensors(*model, out / "merged.safetensors");
    write(out, "merged_last_hidden_state", model->forward(x, full_mask));
  }
  return result;
}

json run_siglip(const json& c, const std::string& weights, const io::SafetensorsFile& inputs,
                const std::filesystem::path& out) {
  VisionTransformerOptions o;
  o.hidden_size = c.at("hidden_size");
  o.intermediate_size = c.at("intermediate_size");
  o.num_layers = c.at("num_hidden_layers");
  o.num_heads = c.at("num_attention_heads");
  o.num_channels = c.value("num_channels", 3);
  o.image_size = c.at("image_size");
  o.patch_size = c.at("patch_size");
  o.layer_norm_eps = c.value("layer_norm_eps", 1e-6);
  if (c.contains("hidden_act")) o.activation = activation_from_name(c["hidden_act"].get<std::string>());
  VisionTransformer model(o);
  LoadOptions options;
  options.mapping.prefix_rewrites = {{"vision_model.", ""}};
  options.mapping.ignore = {"vision_model.head.**"};
  const auto report = load_weights(*model, weights, options);
  torch::NoGradGuard no_grad;
  write(out, "last_hidden_state", model->forward(input(inputs, "pixel_values")));
  return report_json(report);
}

json run_time_embedding(const json& c, const io::SafetensorsFile& inputs, const std::filesystem::path& out) {
  const auto convention = c.at("convention").get<std::string>();
  const int64_t dim = c.at("dim");
  SinusoidalEmbeddingOptions o;
  if (convention == "pi0") {
    o = SinusoidalEmbeddingOptions::pi0(dim, c.value("min_period", 4e-3), c.value("max_period", 4.0));
  } else if (convention == "diffusers") {
    o = SinusoidalEmbeddingOptions::diffusers(dim, c.value("flip_sin_to_cos", false),
                                              c.value("downscale_freq_shift", 1.0),
                                              c.value("max_period", 10000.0), c.value("scale", 1.0));
  } else {
    throw InvalidArgument("unknown convention '" + convention + "' (pi0, diffusers)");
  }
  write(out, "embedding", sinusoidal_embedding(input(inputs, "t"), o));
  return json::object();
}

}  // namespace

int main(int argc, char** argv) {
  if (argc == 4 && std::string(argv[1]) == "state_dict") {
    try {
      const auto state = read_state_dict(argv[2]);
      write_state_dict_safetensors(state, argv[3]);
      json names = json::array();
      for (const auto& [name, tensor] : state) names.push_back(name);
      std::cout << json{{"tensors", names}}.dump() << "\n";
      return 0;
    } catch (const std::exception& e) {
      std::fprintf(stderr, "model_parity_tool: %s\n", e.what());
      return 1;
    }
  }
  if (argc != 6) {
    std::fprintf(
        stderr,
        "usage: model_parity_tool decoder|siglip_vision|time_embedding CONFIG WEIGHTS INPUTS OUT_DIR\n"
        "       model_parity_tool state_dict WEIGHTS OUT.safetensors\n");
    return 2;
  }
  try {
    torch::set_num_threads(1);
    const std::string block = argv[1];
    const auto config = read_json(argv[2]);
    const auto inputs = io::SafetensorsFile::open(argv[4]);
    const std::filesystem::path out = argv[5];
    std::filesystem::create_directories(out);
    json report;
    if (block == "decoder") {
      report = run_decoder(config, argv[3], inputs, out);
    } else if (block == "siglip_vision") {
      report = run_siglip(config, argv[3], inputs, out);
    } else if (block == "time_embedding") {
      report = run_time_embedding(config, inputs, out);
    } else {
      std::fprintf(stderr, "model_parity_tool: unknown block '%s'\n", block.c_str());
      return 2;
    }
    std::cout << report.dump() << "\n";
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "model_parity_tool: %s\n", e.what());
    return 1;
  }
}
