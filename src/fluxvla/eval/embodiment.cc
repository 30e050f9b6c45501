#include "fluxvla/eval/embodiment.h"

#include <algorithm>
#include <map>
#include <set>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/core/text.h"

namespace fluxvla::eval {

namespace {

// Why these: GR-1 (RoboCasa GR-1 tabletop, FluxVLA's GR-1 evaluator: 29-D absolute joints),
// ALOHA (gym-aloha / our AlohaTask: 14-D, each arm 6 joints + gripper), and our tabletop
// single arm (LIBERO's 8-D state: grip position, rotation vector, finger positions).
const std::map<std::string, std::vector<BodyPart>>& conventions() {
  static const std::map<std::string, std::vector<BodyPart>> table = {
      {"gr1", {{"left_arm", 7}, {"right_arm", 7}, {"left_hand", 6}, {"right_hand", 6}, {"waist", 3}}},
      {"aloha", {{"left_arm", 6}, {"left_gripper", 1}, {"right_arm", 6}, {"right_gripper", 1}}},
      {"panda_eef", {{"eef_pos", 3}, {"eef_rotvec", 3}, {"gripper", 2}}},
  };
  return table;
}

}  // namespace

int64_t EmbodimentLayout::dim() const {
  int64_t d = 0;
  for (const BodyPart& p : parts) d += p.dim;
  return d;
}

std::string EmbodimentLayout::describe() const {
  std::vector<std::string> items;
  for (const BodyPart& p : parts) items.push_back(fmt::format("{} {}", p.name, p.dim));
  return join(items);
}

std::vector<std::string> known_embodiment_conventions() {
  std::vector<std::string> names;
  for (const auto& [name, parts] : conventions()) names.push_back(name);
  return names;
}

EmbodimentLayout parse_embodiment_layout(const ConfigValue& spec, const std::string& where) {
  EmbodimentLayout layout;
  if (spec.is_string()) {
    std::string name = spec.as_string();
    bool alphabetical = false;
    if (const size_t colon = name.find(':'); colon != std::string::npos) {
      const std::string order = name.substr(colon + 1);
      if (order != "alphabetical")
        throw ConfigError(
            fmt::format("{}: unknown part order '{}' in '{}' (only ':alphabetical')", where, order, name));
      alphabetical = true;
      name = name.substr(0, colon);
    }
    const auto it = conventions().find(name);
    if (it == conventions().end()) {
      throw ConfigError(fmt::format("{}: unknown embodiment convention '{}' (known: {}){}", where, name,
                                    join(known_embodiment_conventions()),
                                    did_you_mean(name, known_embodiment_conventions())));
    }
    layout.parts = it->second;
    if (alphabetical)
      std::sort(layout.parts.begin(), layout.parts.end(),
                [](const BodyPart& a, const BodyPart& b) { return a.name < b.name; });
    return layout;
  }
  if (!spec.is_list() || spec.as_list().empty()) {
    throw ConfigError(
        fmt::format("{}: expected a convention name or a non-empty list of {{part: dim}}, got {}", where,
                    spec.kind_name()));
  }
  std::set<std::string> seen;
  for (size_t i = 0; i < spec.as_list().size(); ++i) {
    const ConfigValue& item = spec.as_list()[i];
    const std::string at = fmt::format("{}[{}]", where, i);
    if (!item.is_map() || item.as_map().size() != 1 || !item.as_map()[0].second.is_int()) {
      throw ConfigError(fmt::format("{}: expected {{part_name: dim}}, got {}", at, item.describe()));
    }
    BodyPart p{item.as_map()[0].first, item.as_map()[0].second.as_int()};
    if (p.dim < 1)
      throw ConfigError(fmt::format("{}: part '{}' has dimension {} (must be >= 1)", at, p.name, p.dim));
    if (!seen.insert(p.name).second)
      throw ConfigError(fmt::format("{}: part '{}' is listed twice", at, p.name));
    layout.parts.push_back(std::move(p));
  }
  return layout;
}

EmbodimentMap::EmbodimentMap(const EmbodimentLayout& from, const EmbodimentLayout& to,
                             const std::string& where)
    : from_dim_(from.dim()) {
  std::map<std::string, std::pair<int64_t, int64_t>> offsets;  // name -> (offset, dim)
  int64_t offset = 0;
  for (const BodyPart& p : from.parts) {
    if (!offsets.emplace(p.name, std::pair{offset, p.dim}).second)
      throw ConfigError(fmt::format("{}: part '{}' appears twice in the source layout", where, p.name));
    offset += p.dim;
  }
  std::vector<std::string> names;
  for (const BodyPart& p : from.parts) names.push_back(p.name);
  for (const BodyPart& p : to.parts) {
    const auto it = offsets.find(p.name);
    if (it == offsets.end()) {
      throw ConfigError(
          fmt::format("{}: part '{}' of the target layout ({}) is missing from the source layout "
                      "({}){}",
                      where, p.name, to.describe(), from.describe(), did_you_mean(p.name, names)));
    }
    if (it->second.second != p.dim) {
      throw ConfigError(fmt::format("{}: part '{}' has {} values in the source layout but {} in the target",
                                    where, p.name, it->second.second, p.dim));
    }
    for (int64_t k = 0; k < p.dim; ++k) index_.push_back(it->second.first + k);
  }
}

namespace {
template <class T>
void gather(const std::vector<int64_t>& index, int64_t from_dim, std::span<const T> in, std::span<T> out) {
  if (static_cast<int64_t>(in.size()) != from_dim || out.size() != index.size()) {
    throw InvalidArgument(fmt::format("embodiment map: {} -> {} values expected, got {} -> {}", from_dim,
                                      index.size(), in.size(), out.size()));
  }
  for (size_t i = 0; i < index.size(); ++i) out[i] = in[static_cast<size_t>(index[i])];
}
}  // namespace

void EmbodimentMap::apply(std::span<const float> in, std::span<float> out) const {
  gather(index_, from_dim_, in, out);
}
void EmbodimentMap::apply(std::span<const double> in, std::span<double> out) const {
  gather(index_, from_dim_, in, out);
}

}  // namespace fluxvla::eval
