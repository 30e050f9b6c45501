// Embodiment mapping as data (issue 15): a flat state or action vector is a sequence of named
// parts (`left_arm` 7, `right_arm` 7, `left_hand` 6, ...). An environment and a policy may order
// the same parts differently (GR-1's simulator reports its 29 joints grouped alphabetically by
// part; the policy was trained on [left_arm, right_arm, left_hand, right_hand, waist]), and the
// mapping gathers each target part by name from the source layout.
//
// Layout specs (config values):
//   "gr1"                     a known convention (known_embodiment_conventions())
//   "gr1:alphabetical"        the same parts sorted by name (a raw simulator layout)
//   [{left_arm: 7}, {waist: 3}, ...]   an explicit list of {part: dim}
// Errors (ConfigError) name the config path and the part: an unknown convention, a part the
// source lacks, a part whose dimension differs, a repeated part.
// Thread-safety: immutable after construction.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "fluxvla/core/config_value.h"

namespace fluxvla::eval {

struct BodyPart {
  std::string name;
  int64_t dim = 0;
};

struct EmbodimentLayout {
  std::vector<BodyPart> parts;
  int64_t dim() const;
  std::string describe() const;  // "left_arm 7, right_arm 7, ..."
};

// Names of the built-in conventions (gr1, aloha, panda_eef).
std::vector<std::string> known_embodiment_conventions();
// Parses a layout spec (see the file comment); `where` names the config path in errors.
EmbodimentLayout parse_embodiment_layout(const ConfigValue& spec, const std::string& where);

// Gathers `to`'s parts from vectors laid out as `from`.
class EmbodimentMap {
 public:
  EmbodimentMap(const EmbodimentLayout& from, const EmbodimentLayout& to, const std::string& where);
  int64_t from_dim() const { return from_dim_; }
  int64_t to_dim() const { return static_cast<int64_t>(index_.size()); }
  // out[i] = in[index[i]]; `in` must have from_dim() values (InvalidArgument otherwise).
  void apply(std::span<const float> in, std::span<float> out) const;
  void apply(std::span<const double> in, std::span<double> out) const;
  const std::vector<int64_t>& index() const { return index_; }

 private:
  int64_t from_dim_ = 0;
  std::vector<int64_t> index_;
};

}  // namespace fluxvla::eval
