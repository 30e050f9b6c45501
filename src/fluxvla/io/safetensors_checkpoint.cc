#include "fluxvla/io/safetensors_checkpoint.h"

#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "fluxvla/core/error.h"
#include "fluxvla/io/atomic_file_writer.h"

namespace fluxvla::io {
namespace fs = std::filesystem;
namespace {

std::string read_text(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError(fmt::format("cannot open '{}': {}", path.string(), std::strerror(errno)));
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

bool is_inside(const fs::path& dir, const fs::path& relative) {
  if (relative.is_absolute() || relative.empty()) return false;
  int depth = 0;
  for (const auto& part : relative.lexically_normal()) {
    if (part == "..") {
      if (--depth < 0) return false;
    } else if (part != ".") {
      ++depth;
    }
  }
  (void)dir;
  return depth > 0;
}

}  // namespace

SafetensorsCheckpoint SafetensorsCheckpoint::open(const fs::path& path) {
  fs::path target = path;
  if (fs::is_directory(target)) {
    if (fs::exists(target / "model.safetensors.index.json")) {
      target /= "model.safetensors.index.json";
    } else if (fs::exists(target / "model.safetensors")) {
      target /= "model.safetensors";
    } else {
      throw IoError(fmt::format(
          "'{}': directory holds neither model.safetensors.index.json nor model.safetensors", path.string()));
    }
  }
  SafetensorsCheckpoint out;
  out.path_ = target.string();
  const std::string name = target.filename().string();
  if (name.size() < 5 || name.substr(name.size() - 5) != ".json") {
    out.shards_.push_back(SafetensorsFile::open(target));
    for (const auto& t : out.shards_[0].tensors()) out.shard_by_name_.emplace(t.name, 0);
    return out;
  }

  const std::string what = out.path_;
  nlohmann::json index;
  try {
    index = nlohmann::json::parse(read_text(target));
  } catch (const nlohmann::json::exception& e) {
    throw FormatError(fmt::format("{}: not valid JSON: {}", what, e.what()));
  }
  if (!index.is_object()) throw FormatError(fmt::format("{}: not a JSON object", what));
  if (index.contains("metadata")) out.index_metadata_json_ = index["metadata"].dump();
  const auto map_it = index.find("weight_map");
  if (map_it == index.end() || !map_it->is_object()) {
    throw FormatError(fmt::format("{}: missing object 'weight_map'", what));
  }
  const fs::path dir = target.parent_path();
  std::map<std::string, size_t> shard_index;
  for (const auto& [tensor, shard_value] : map_it->items()) {
    if (!shard_value.is_string()) {
      throw FormatError(fmt::format("{}: weight_map['{}'] is not a string", what, tensor));
    }
    const std::string shard = shard_value.get<std::string>();
    if (!is_inside(dir, shard)) {
      throw FormatError(
          fmt::format("{}: weight_map['{}'] = '{}' leaves the checkpoint directory", what, tensor, shard));
    }
    auto it = shard_index.find(shard);
    if (it == shard_index.end()) {
      out.shards_.push_back(with_context(fmt::format("{}: shard of tensor '{}'", what, tensor),
                                         [&] { return SafetensorsFile::open(dir / shard); }));
      it = shard_index.emplace(shard, out.shards_.size() - 1).first;
    }
    if (!out.shards_[it->second].contains(tensor)) {
      throw FormatError(
          fmt::format("{}: tensor '{}' is mapped to '{}' which does not contain it", what, tensor, shard));
    }
    out.shard_by_name_.emplace(tensor, it->second);
  }
  // A tensor stored in two shards makes the checkpoint ambiguous.
  std::map<std::string, size_t> holder;
  for (size_t s = 0; s < out.shards_.size(); ++s) {
    for (const auto& t : out.shards_[s].tensors()) {
      const auto [it, inserted] = holder.emplace(t.name, s);
      if (!inserted) {
        throw FormatError(fmt::format("{}: tensor '{}' is stored in both '{}' and '{}'", what, t.name,
                                      out.shards_[it->second].path(), out.shards_[s].path()));
      }
    }
  }
  return out;
}

std::vector<std::string> SafetensorsCheckpoint::tensor_names() const {
  std::vector<std::string> names;
  names.reserve(shard_by_name_.size());
  for (const auto& [name, shard] : shard_by_name_) names.push_back(name);
  return names;
}

bool SafetensorsCheckpoint::contains(std::string_view name) const {
  return shard_by_name_.find(name) != shard_by_name_.end();
}

const SafetensorsTensorInfo& SafetensorsCheckpoint::info(std::string_view name) const {
  const auto it = shard_by_name_.find(name);
  if (it == shard_by_name_.end()) {
    throw InvalidArgument(
        fmt::format("{}: no tensor named '{}' ({} tensors)", path_, name, shard_by_name_.size()));
  }
  return shards_[it->second].info(name);
}

Array SafetensorsCheckpoint::tensor(std::string_view name) const {
  const auto it = shard_by_name_.find(name);
  if (it == shard_by_name_.end()) {
    throw InvalidArgument(
        fmt::format("{}: no tensor named '{}' ({} tensors)", path_, name, shard_by_name_.size()));
  }
  return shards_[it->second].tensor(name);
}

const std::string& SafetensorsCheckpoint::shard_of(std::string_view name) const {
  const auto it = shard_by_name_.find(name);
  if (it == shard_by_name_.end()) throw InvalidArgument(fmt::format("{}: no tensor named '{}'", path_, name));
  return shards_[it->second].path();
}

fs::path write_safetensors_sharded(const fs::path& directory, const NamedArrays& tensors,
                                   const ShardedWriteOptions& options,
                                   const std::map<std::string, std::string>& metadata) {
  std::vector<NamedArrays> groups(1);
  uint64_t current = 0, total = 0;
  for (const auto& entry : tensors) {
    const uint64_t n = entry.second.nbytes();
    if (!groups.back().empty() && current + n > options.max_shard_bytes) {
      groups.emplace_back();
      current = 0;
    }
    groups.back().push_back(entry);
    current += n;
    total += n;
  }
  fs::create_directories(directory);
  if (groups.size() == 1) {
    const fs::path single = directory / (options.base_name + ".safetensors");
    write_safetensors(single, tensors, metadata);
    return single;
  }
  nlohmann::ordered_json weight_map = nlohmann::ordered_json::object();
  for (size_t g = 0; g < groups.size(); ++g) {
    const std::string shard =
        fmt::format("{}-{:05d}-of-{:05d}.safetensors", options.base_name, g + 1, groups.size());
    write_safetensors(directory / shard, groups[g], metadata);
    for (const auto& entry : groups[g]) weight_map[entry.first] = shard;
  }
  nlohmann::ordered_json index;
  index["metadata"] = {{"total_size", total}};
  index["weight_map"] = std::move(weight_map);
  const fs::path index_path = directory / (options.base_name + ".safetensors.index.json");
  AtomicFileWriter out(index_path);
  out.write(index.dump(2) + "\n");
  out.commit();
  return index_path;
}

}  // namespace fluxvla::io
