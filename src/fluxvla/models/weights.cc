// Weight import / export and the Array <-> Tensor boundary (weights.h, tensor_convert.h).
#include <algorithm>
#include <cstring>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <string>

#include "fluxvla/core/array.h"
#include "fluxvla/core/check.h"
#include "fluxvla/io/safetensors.h"
#include "fluxvla/io/safetensors_checkpoint.h"
#include "fluxvla/models/tensor_convert.h"
#include "fluxvla/models/torch_pickle.h"
#include "fluxvla/models/weights.h"

namespace fluxvla::models {
namespace {

std::string sizes_str(const torch::Tensor& t) {
  const auto sizes = t.sizes();
  return shape_to_string(Shape(sizes.begin(), sizes.end()));
}

// The first `limit` names, comma separated, with "... (N more)" after.
std::string name_list(const std::vector<std::string>& names, size_t limit = 20) {
  std::string out;
  for (size_t i = 0; i < names.size() && i < limit; ++i) {
    if (i) out += ", ";
    out += "'" + names[i] + "'";
  }
  if (names.size() > limit) out += fmt::format(", ... ({} more)", names.size() - limit);
  return out;
}

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

bool match_from(const std::string& p, size_t pi, const std::string& s, size_t si,
                std::vector<std::string>* caps) {
  if (pi == p.size()) return si == s.size();
  if (p[pi] == '*') {
    const bool any = pi + 1 < p.size() && p[pi + 1] == '*';
    const size_t next = pi + (any ? 2 : 1);
    for (size_t end = si + 1; end <= s.size(); ++end) {
      if (!any && s[end - 1] == '.') break;
      if (caps) caps->push_back(s.substr(si, end - si));
      if (match_from(p, next, s, end, caps)) return true;
      if (caps) caps->pop_back();
    }
    return false;
  }
  return si < s.size() && p[pi] == s[si] && match_from(p, pi + 1, s, si + 1, caps);
}

// The wildcard tokens of a pattern in order: "*" or "**".
std::vector<std::string> wildcards(const std::string& pattern) {
  std::vector<std::string> out;
  for (size_t i = 0; i < pattern.size(); ++i) {
    if (pattern[i] != '*') continue;
    if (i + 1 < pattern.size() && pattern[i + 1] == '*') {
      out.push_back("**");
      ++i;
    } else {
      out.push_back("*");
    }
  }
  return out;
}

std::string substitute(const std::string& to, const std::vector<std::string>& caps) {
  std::string out;
  size_t next = 0;
  for (size_t i = 0; i < to.size(); ++i) {
    if (to[i] != '*') {
      out += to[i];
      continue;
    }
    if (i + 1 < to.size() && to[i + 1] == '*') ++i;
    out += next < caps.size() ? caps[next] : std::string();
    ++next;
  }
  return out;
}

void flatten_archive(torch::serialize::InputArchive& archive, const std::string& prefix, StateDict* out) {
  for (const auto& key : archive.keys()) {
    torch::Tensor tensor;
    if (archive.try_read(key, tensor)) {
      out->emplace_back(prefix + key, tensor);
      continue;
    }
    torch::serialize::InputArchive child;
    if (archive.try_read(key, child)) flatten_archive(child, prefix + key + ".", out);
    // Other attributes (the `training` flag, ints, strings) carry no weights.
  }
}

StateDict read_safetensors(const std::filesystem::path& path) {
  const auto checkpoint = io::SafetensorsCheckpoint::open(path);
  StateDict out;
  for (const auto& tensor_name : checkpoint.tensor_names()) {
    out.emplace_back(tensor_name, tensor_from_array(checkpoint.tensor(tensor_name)));
  }
  return out;
}

// A C++ torch::save archive (torch::serialize, TorchScript layout with constants.pkl) or, for
// a file that is not a zip, whatever torch::serialize can still load.
StateDict read_serialize_archive(const std::filesystem::path& path, bool is_zip) {
  const std::string what = path.string();
  StateDict out;
  try {
    torch::serialize::InputArchive archive;
    archive.load_from(path.string());
    flatten_archive(archive, "", &out);
  } catch (const c10::Error& e) {
    const std::string error = e.what_without_backtrace();
    throw FormatError(fmt::format(
        "{}: neither a libtorch archive ({}) nor a torch.save checkpoint ({})", what,
        error.substr(0, error.find('\n')),
        is_zip ? "a zip archive without data.pkl"
               : "a zip archive, torch >= 1.6; also read: safetensors, a directory with model.safetensors or "
                 "pytorch_model.bin"));
  }
  FLUXVLA_THROW_UNLESS(!out.empty(), FormatError, "{}: archive holds no tensors", what);
  return out;
}

// A single file that is not safetensors: torch.save (our reader) or torch::save (libtorch).
StateDict read_torch_file(const std::filesystem::path& path) {
  switch (classify_torch_file(path)) {
    case TorchFileKind::kPickle: {
      auto out = read_torch_pickle(path);
      FLUXVLA_THROW_UNLESS(!out.empty(), FormatError, "{}: checkpoint holds no tensors", path.string());
      return out;
    }
    case TorchFileKind::kLegacy:
      throw FormatError(fmt::format(
          "{}: legacy torch.save format (torch < 1.6 or _use_new_zipfile_serialization=False) is not "
          "supported; re-save it with torch >= 1.6 (torch.save(torch.load(f), f)) or as safetensors",
          path.string()));
    case TorchFileKind::kTorchScript:
    case TorchFileKind::kOtherZip: return read_serialize_archive(path, true);
    case TorchFileKind::kNotZip: break;
  }
  return read_serialize_archive(path, false);
}

bool is_relative_inside(const std::string& shard) {
  const std::filesystem::path p(shard);
  if (shard.empty() || p.is_absolute() || p.has_root_name()) return false;
  for (const auto& part : p) {
    if (part == "..") return false;
  }
  return true;
}

// pytorch_model.bin.index.json: {"weight_map": {"name": "pytorch_model-00001-of-00002.bin", ...}}.
// Tensors in weight_map (sorted by name); a shard's tensors that weight_map does not list are
// ignored, as io::SafetensorsCheckpoint does for safetensors shards.
StateDict read_torch_shards(const std::filesystem::path& index_path) {
  const std::string what = index_path.string();
  std::ifstream in(index_path);
  FLUXVLA_THROW_UNLESS(in.good(), IoError, "{}: cannot open: {}", what, std::strerror(errno));
  nlohmann::json index;
  try {
    index = nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw FormatError(fmt::format("{}: invalid JSON: {}", what, e.what()));
  }
  FLUXVLA_THROW_UNLESS(index.is_object() && index.contains("weight_map") && index["weight_map"].is_object(),
                       FormatError, "{}: no weight_map object", what);
  bool all_safetensors = !index["weight_map"].empty();
  for (const auto& [name, shard_value] : index["weight_map"].items()) {
    all_safetensors = all_safetensors && shard_value.is_string() &&
                      ends_with(shard_value.get<std::string>(), ".safetensors");
  }
  if (all_safetensors) return read_safetensors(index_path);
  // Every entry is checked before any shard is read.
  for (const auto& [name, shard_value] : index["weight_map"].items()) {
    FLUXVLA_THROW_UNLESS(shard_value.is_string(), FormatError, "{}: weight_map['{}'] is not a string", what,
                         name);
    const std::string shard = shard_value.get<std::string>();
    FLUXVLA_THROW_UNLESS(is_relative_inside(shard), FormatError,
                         "{}: weight_map['{}'] = '{}' leaves the checkpoint directory", what, name, shard);
  }
  const auto dir = index_path.parent_path();
  std::map<std::string, std::map<std::string, torch::Tensor>> shards;  // file -> name -> tensor
  std::map<std::string, std::string> holder;                           // tensor name -> shard
  StateDict out;
  for (const auto& [name, shard_value] : index["weight_map"].items()) {
    const std::string shard = shard_value.get<std::string>();
    auto it = shards.find(shard);
    if (it == shards.end()) {
      const auto state = with_context(fmt::format("{}: shard of tensor '{}'", what, name),
                                      [&] { return read_torch_file(dir / shard); });
      std::map<std::string, torch::Tensor> tensors;
      for (const auto& [tensor_name, tensor] : state) {
        const auto [prior, inserted] = holder.emplace(tensor_name, shard);
        FLUXVLA_THROW_UNLESS(inserted, FormatError, "{}: tensor '{}' is stored in both '{}' and '{}'", what,
                             tensor_name, prior->second, shard);
        tensors.emplace(tensor_name, tensor);
      }
      it = shards.emplace(shard, std::move(tensors)).first;
    }
    const auto found = it->second.find(name);
    FLUXVLA_THROW_UNLESS(found != it->second.end(), FormatError,
                         "{}: tensor '{}' is mapped to '{}' which does not contain it", what, name, shard);
    out.emplace_back(name, found->second);
  }
  return out;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Array <-> Tensor

torch::Dtype to_torch_dtype(DType dtype) {
  switch (dtype) {
    case DType::kBool: return torch::kBool;
    case DType::kUInt8: return torch::kUInt8;
    case DType::kInt8: return torch::kInt8;
    case DType::kInt16: return torch::kInt16;
    case DType::kInt32: return torch::kInt32;
    case DType::kInt64: return torch::kInt64;
    case DType::kFloat16: return torch::kFloat16;
    case DType::kBFloat16: return torch::kBFloat16;
    case DType::kFloat32: return torch::kFloat32;
    case DType::kFloat64: return torch::kFloat64;
  }
  throw InvalidArgument("to_torch_dtype: unknown dtype");
}

DType from_torch_dtype(torch::Dtype dtype) {
  switch (dtype) {
    case torch::kBool: return DType::kBool;
    case torch::kUInt8: return DType::kUInt8;
    case torch::kInt8: return DType::kInt8;
    case torch::kInt16: return DType::kInt16;
    case torch::kInt32: return DType::kInt32;
    case torch::kInt64: return DType::kInt64;
    case torch::kFloat16: return DType::kFloat16;
    case torch::kBFloat16: return DType::kBFloat16;
    case torch::kFloat32: return DType::kFloat32;
    case torch::kFloat64: return DType::kFloat64;
    default: throw InvalidArgument(fmt::format("torch dtype {} has no fluxvla::DType", c10::toString(dtype)));
  }
}

torch::Tensor tensor_from_array(const Array& array) {
  const auto& shape = array.shape();
  const auto options = torch::TensorOptions().dtype(to_torch_dtype(array.dtype()));
  if (array.numel() == 0) return torch::empty(shape, options);
  // The deleter owns a shallow copy of the Array: the bytes live as long as the tensor.
  return torch::from_blob(
      const_cast<void*>(array.raw()), shape, [keep = array](void*) {}, options);
}

Array array_from_tensor(const torch::Tensor& tensor) {
  const auto t = tensor.detach().to(torch::kCPU).contiguous();
  const auto sizes = t.sizes();
  Array out = Array::zeros(from_torch_dtype(t.scalar_type()), Shape(sizes.begin(), sizes.end()));
  if (out.nbytes()) std::memcpy(out.raw_mutable(), t.data_ptr(), out.nbytes());
  return out;
}

// ---------------------------------------------------------------------------------------------
// Name mapping

bool match_name_pattern(const std::string& pattern, const std::string& name,
                        std::vector<std::string>* captures) {
  if (captures) captures->clear();
  return match_from(pattern, 0, name, 0, captures);
}

void NameMapping::validate() const {
  for (size_t i = 0; i < patterns.size(); ++i) {
    const auto& rule = patterns[i];
    FLUXVLA_THROW_UNLESS(!rule.from.empty(), InvalidArgument,
                         "name mapping: patterns[{}] has an empty 'from'", i);
    FLUXVLA_THROW_UNLESS(
        wildcards(rule.from) == wildcards(rule.to), InvalidArgument,
        "name mapping: patterns[{}] '{}' -> '{}': 'to' must use the same wildcards in the same "
        "order as 'from'",
        i, rule.from, rule.to);
  }
  for (size_t i = 0; i < prefix_rewrites.size(); ++i) {
    FLUXVLA_THROW_UNLESS(!prefix_rewrites[i].from.empty(), InvalidArgument,
                         "name mapping: prefix_rewrites[{}] has an empty 'from'", i);
  }
}

std::optional<std::string> NameMapping::map(const std::string& name) const {
  for (const auto& pattern : ignore) {
    if (match_name_pattern(pattern, name)) return std::nullopt;
  }
  std::string out = name;
  for (const auto& rule : prefix_rewrites) {
    if (out.compare(0, rule.from.size(), rule.from) == 0) {
      out = rule.to + out.substr(rule.from.size());
      break;
    }
  }
  std::vector<std::string> caps;
  for (const auto& rule : patterns) {
    if (match_name_pattern(rule.from, out, &caps)) {
      out = substitute(rule.to, caps);
      break;
    }
  }
  return out;
}

std::string LoadReport::summary() const {
  std::string out = fmt::format("loaded {}, missing {}", loaded.size(), missing.size());
  if (!missing.empty()) out += " (" + name_list(missing, 5) + ")";
  out += fmt::format(", unexpected {}", unexpected.size());
  if (!unexpected.empty()) out += " (" + name_list(unexpected, 5) + ")";
  out += fmt::format(", ignored {}, converted {}", ignored.size(), converted.size());
  return out;
}

// ---------------------------------------------------------------------------------------------
// Import

StateDict read_state_dict(const std::filesystem::path& path) {
  namespace fs = std::filesystem;
  std::error_code ec;
  FLUXVLA_THROW_UNLESS(fs::exists(path, ec), IoError, "{}: no such file or directory", path.string());
  const std::string name = path.filename().string();
  if (fs::is_directory(path, ec)) {
    for (const char* file : {"model.safetensors.index.json", "model.safetensors"}) {
      if (fs::exists(path / file, ec)) return read_safetensors(path / file);
    }
    if (fs::exists(path / "pytorch_model.bin.index.json", ec)) {
      return read_torch_shards(path / "pytorch_model.bin.index.json");
    }
    if (fs::exists(path / "pytorch_model.bin", ec)) return read_torch_file(path / "pytorch_model.bin");
    throw IoError(
        fmt::format("'{}': directory holds none of model.safetensors.index.json, model.safetensors, "
                    "pytorch_model.bin.index.json, pytorch_model.bin",
                    path.string()));
  }
  if (ends_with(name, ".safetensors") || ends_with(name, ".safetensors.index.json"))
    return read_safetensors(path);
  if (ends_with(name, ".index.json")) return read_torch_shards(path);
  return read_torch_file(path);
}

LoadReport load_state_dict(torch::nn::Module& module, const StateDict& state, const LoadOptions& options,
                           const std::string& source) {
  return with_context(source, [&] {
    options.mapping.validate();
    // Module tensors by name, in module order.
    std::vector<std::pair<std::string, torch::Tensor>> targets;
    for (const auto& item : module.named_parameters(true)) {
      if (item.value().defined()) targets.emplace_back(item.key(), item.value());
    }
    for (const auto& item : module.named_buffers(true)) {
      if (item.value().defined()) targets.emplace_back(item.key(), item.value());
    }
    std::map<std::string, size_t> target_index;
    for (size_t i = 0; i < targets.size(); ++i) target_index.emplace(targets[i].first, i);

    LoadReport report;
    std::map<size_t, std::pair<std::string, torch::Tensor>>
        assigned;  // target index -> (checkpoint name, tensor)
    std::vector<std::string> problems;
    for (const auto& [name, tensor] : state) {
      const auto mapped = options.mapping.map(name);
      if (!mapped) {
        report.ignored.push_back(name);
        continue;
      }
      if (*mapped != name) report.renamed.emplace(name, *mapped);
      const auto it = target_index.find(*mapped);
      if (it == target_index.end()) {
        report.unexpected.push_back(*mapped);
        continue;
      }
      const std::string label = *mapped == name ? fmt::format("tensor '{}'", name)
                                                : fmt::format("tensor '{}' (checkpoint '{}')", *mapped, name);
      if (const auto prior = assigned.find(it->second); prior != assigned.end()) {
        throw InvalidArgument(fmt::format("checkpoint tensors '{}' and '{}' both map to '{}'",
                                          prior->second.first, name, *mapped));
      }
      const auto& target = targets[it->second].second;
      if (!tensor.sizes().equals(target.sizes())) {
        problems.push_back(fmt::format("{}: checkpoint shape {} != module shape {}", label, sizes_str(tensor),
                                       sizes_str(target)));
        continue;
      }
      if (tensor.scalar_type() != target.scalar_type()) {
        const bool both_float =
            torch::isFloatingType(tensor.scalar_type()) && torch::isFloatingType(target.scalar_type());
        if (!both_float || !options.allow_dtype_conversion) {
          problems.push_back(fmt::format(
              "{}: checkpoint dtype {} != module dtype {}{}", label, c10::toString(tensor.scalar_type()),
              c10::toString(target.scalar_type()), both_float ? " (dtype conversion disabled)" : ""));
          continue;
        }
        report.converted.push_back(*mapped);
      }
      assigned.emplace(it->second, std::make_pair(name, tensor));
    }
    if (!problems.empty()) {
      std::string message = fmt::format("{} tensor{} do not fit the module: ", problems.size(),
                                        problems.size() == 1 ? "" : "s");
      for (size_t i = 0; i < problems.size() && i < 20; ++i) message += (i ? "; " : "") + problems[i];
      if (problems.size() > 20) message += fmt::format("; ... ({} more)", problems.size() - 20);
      throw InvalidArgument(message);
    }
    for (size_t i = 0; i < targets.size(); ++i) {
      if (!assigned.count(i)) report.missing.push_back(targets[i].first);
    }
    if (options.strict && !report.complete()) {
      throw InvalidArgument(fmt::format("strict load: {} missing [{}], {} unexpected [{}]",
                                        report.missing.size(), name_list(report.missing),
                                        report.unexpected.size(), name_list(report.unexpected)));
    }
    torch::NoGradGuard no_grad;
    for (const auto& [index, entry] : assigned) {
      targets[index].second.copy_(entry.second);
      report.loaded.push_back(targets[index].first);
    }
    return report;
  });
}

LoadReport load_weights(torch::nn::Module& module, const std::filesystem::path& path,
                        const LoadOptions& options) {
  return with_context("loading weights '" + path.string() + "'", [&] {
    const auto state = read_state_dict(path);
    return load_state_dict(module, state, options, path.filename().string());
  });
}

// ---------------------------------------------------------------------------------------------
// Export

StateDict module_state_dict(const torch::nn::Module& module) {
  StateDict out;
  for (const auto& item : module.named_parameters(true)) {
    if (item.value().defined()) out.emplace_back(item.key(), item.value());
  }
  for (const auto& item : module.named_buffers(true)) {
    if (item.value().defined()) out.emplace_back(item.key(), item.value());
  }
  return out;
}

void write_state_dict_safetensors(const StateDict& state, const std::filesystem::path& path,
                                  const std::map<std::string, std::string>& metadata) {
  io::NamedArrays arrays;
  arrays.reserve(state.size());
  for (const auto& [name, tensor] : state) {
    arrays.emplace_back(name,
                        with_context("tensor '" + name + "'", [&] { return array_from_tensor(tensor); }));
  }
  io::write_safetensors(path, arrays, metadata);
}

void save_safetensors(const torch::nn::Module& module, const std::filesystem::path& path,
                      const std::map<std::string, std::string>& metadata) {
  write_state_dict_safetensors(module_state_dict(module), path, metadata);
}

}  // namespace fluxvla::models
