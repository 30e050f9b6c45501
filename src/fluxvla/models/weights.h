// Weight import and export: named tensors from safetensors (a file, or HF shards with
// model.safetensors.index.json), a Python torch.save checkpoint or a libtorch archive, renamed by
// a NameMapping, checked against a module's parameters and buffers, then copied in. Export writes
// a module's tensors to safetensors atomically.
//
//   LoadOptions options;
//   options.mapping.prefix_rewrites = {{"vision_model.", ""}};
//   options.mapping.ignore = {"vision_model.head.**"};
//   LoadReport report = load_weights(*vision, "siglip/", options);   // throws on any problem
//
// Names are the module's named_parameters() / named_buffers() keys ("layers.0.mlp.up_proj.weight"),
// i.e. PyTorch state_dict names.
#pragma once

#include <torch/torch.h>

#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace fluxvla::models {

// Named tensors in file order (safetensors: sorted by name; torch.save: pickle order; archives:
// archive order).
using StateDict = std::vector<std::pair<std::string, torch::Tensor>>;

struct NameRule {
  std::string from;
  std::string to;
};

// Checkpoint name -> module name.
//  1. ignore: a checkpoint name matching any pattern is dropped (reported as ignored).
//  2. prefix_rewrites, in order: the first rule whose `from` is a prefix of the name replaces
//     that prefix by `to` ("" removes it). At most one prefix rule applies.
//  3. patterns, in order, on the result of 2: the first rule whose `from` matches the whole name
//     rewrites it to `to` with the wildcards substituted in order. At most one pattern applies.
// Patterns (ignore and pattern rules): `*` matches one or more characters other than '.', `**`
// one or more characters of any kind; everything else is literal (no regex).
// `to` must contain the same wildcards, in the same order, as `from` (validate() checks).
struct NameMapping {
  std::vector<NameRule> prefix_rewrites;
  std::vector<NameRule> patterns;
  std::vector<std::string> ignore;

  // Throws InvalidArgument naming the rule when a pattern's `to` has other wildcards than `from`.
  void validate() const;
  // nullopt when ignored.
  std::optional<std::string> map(const std::string& name) const;
};

// Whole-name match of `pattern` (wildcards as above); captures receive the wildcard matches.
bool match_name_pattern(const std::string& pattern, const std::string& name,
                        std::vector<std::string>* captures = nullptr);

struct LoadOptions {
  NameMapping mapping;
  // strict: any module tensor without a checkpoint tensor (missing) or checkpoint tensor without
  // a module tensor (unexpected) is an error. Not strict: they are only reported.
  bool strict = true;
  // Convert floating dtypes (bfloat16 / float16 checkpoint -> float32 module, ...). When false a
  // dtype difference is an error. Integer <-> float conversion is always an error.
  bool allow_dtype_conversion = true;
};

struct LoadReport {
  std::vector<std::string> loaded;             // module names that received a tensor
  std::vector<std::string> missing;            // module names without a checkpoint tensor
  std::vector<std::string> unexpected;         // checkpoint names (after mapping) the module lacks
  std::vector<std::string> ignored;            // checkpoint names dropped by mapping.ignore
  std::vector<std::string> converted;          // module names loaded with a dtype conversion
  std::map<std::string, std::string> renamed;  // checkpoint name -> module name, where they differ

  bool complete() const { return missing.empty() && unexpected.empty(); }
  // "loaded 40, missing 0, unexpected 2 (a, b), ignored 3, converted 0"
  std::string summary() const;
};

// Reads every tensor of `path`:
//  - a directory, the first present of: model.safetensors.index.json (shards) or
//    model.safetensors (io::SafetensorsCheckpoint), pytorch_model.bin.index.json (torch.save
//    shards, below) or pytorch_model.bin (a torch.save file); none: IoError;
//  - *.safetensors or *.safetensors.index.json: io::SafetensorsCheckpoint;
//  - another *.index.json (pytorch_model.bin.index.json): {"weight_map": {name: shard}}, each shard
//    read as a file (below), shard paths inside the index's directory; the tensors weight_map
//    lists, sorted by name (a shard's unlisted tensors are ignored; a listed tensor missing from
//    its shard, or one stored in two shards, is a FormatError). An index whose shards are all
//    .safetensors goes to io::SafetensorsCheckpoint;
//  - anything else, by content:
//    * a Python torch.save zip (torch >= 1.6; also C++ torch::pickle_save): read by our restricted
//      unpickler (torch_pickle.h: dicts / OrderedDicts of tensors, e.g. model.state_dict();
//      nested dicts flattened with '.', non-tensor leaves such as "epoch": 3 ignored; no code is
//      ever executed: any other pickled global is a FormatError naming it);
//    * a C++ torch::save archive (TorchScript layout, constants.pkl) via torch::serialize: a
//      module or named tensors, nested archives flattened with '.';
//    * the legacy non-zip torch.save format (torch < 1.6): FormatError saying so.
// Order: safetensors sorted by name; torch.save files in pickle order; archives in archive order.
// safetensors tensors are zero-copy read-only views of the mapping (do not write them); torch.save
// tensors are contiguous copies owning their memory (tensors that shared a storage in Python,
// e.g. tied weights, come back as separate copies).
// Throws IoError / FormatError naming the path (and the tensor) on unreadable or malformed files.
StateDict read_state_dict(const std::filesystem::path& path);

// Validates everything first, then copies under NoGradGuard, so a throwing call leaves the
// module unchanged. Errors (InvalidArgument, naming `source`):
//  - shape mismatch: "tensor 'layers.0.mlp.up_proj.weight' (checkpoint 'model.layers.0...'):
//    checkpoint shape [64, 32] != module shape [64, 16]" (always, strict or not);
//  - dtype not convertible (see LoadOptions);
//  - two checkpoint names mapped onto one module name;
//  - strict: the missing and unexpected names (the first 20 of each, with counts).
LoadReport load_state_dict(torch::nn::Module& module, const StateDict& state, const LoadOptions& options = {},
                           const std::string& source = "<state dict>");

// read_state_dict + load_state_dict, errors prefixed with "loading weights '<path>'".
LoadReport load_weights(torch::nn::Module& module, const std::filesystem::path& path,
                        const LoadOptions& options = {});

// Parameters then buffers (recursively), by state_dict name. Tensors are the module's own (not
// copies); detach / clone before modifying.
StateDict module_state_dict(const torch::nn::Module& module);

// Writes `state` as one safetensors file, atomically (io::write_safetensors). Tensors are
// copied to contiguous CPU memory. Throws InvalidArgument on duplicate names or unsupported
// dtypes, IoError on OS failures (nothing is left under `path` then).
void write_state_dict_safetensors(const StateDict& state, const std::filesystem::path& path,
                                  const std::map<std::string, std::string>& metadata = {});
// module_state_dict + write_state_dict_safetensors.
void save_safetensors(const torch::nn::Module& module, const std::filesystem::path& path,
                      const std::map<std::string, std::string>& metadata = {});

}  // namespace fluxvla::models
