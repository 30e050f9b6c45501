#include "fluxvla/runtime/postprocess/post_process_options.h"

#include <cmath>
#include <set>

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::postprocess {
namespace {

void check_limits(const char* key, const std::vector<double>& values) {
  if (values.empty()) throw ConfigError(fmt::format("{}: must list at least one value", key));
  for (size_t i = 0; i < values.size(); ++i) {
    if (!(values[i] > 0) || !std::isfinite(values[i])) {
      throw ConfigError(fmt::format("{}[{}] = {}: must be > 0 and finite", key, i, values[i]));
    }
  }
}

}  // namespace

void CommonPostProcessOptions::validate_common() const {
  check_limits("max_velocity", max_velocity);
  check_limits("max_acceleration", max_acceleration);
  check_limits("max_jerk", max_jerk);
  std::set<int64_t> seen;
  for (size_t i = 0; i < joint_indices.size(); ++i) {
    if (joint_indices[i] < 0) {
      throw ConfigError(fmt::format("joint_indices[{}] = {}: must be >= 0", i, joint_indices[i]));
    }
    if (!seen.insert(joint_indices[i]).second) {
      throw ConfigError(fmt::format("joint_indices[{}] = {}: listed twice", i, joint_indices[i]));
    }
  }
  if (stitch_steps < 0) throw ConfigError(fmt::format("stitch_steps = {}: must be >= 0", stitch_steps));
  if (num_threads < 1 || num_threads > 64) {
    throw ConfigError(fmt::format("num_threads = {}: must be in [1, 64]", num_threads));
  }
  if (!(limit_tolerance >= 0) || !(limit_tolerance < 1)) {
    throw ConfigError(fmt::format("limit_tolerance = {}: must be in [0, 1)", limit_tolerance));
  }
}

void CommonPostProcessOptions::check_layout(const std::string& path, int64_t horizon,
                                            int64_t action_dim) const {
  const std::string prefix = path.empty() ? std::string() : path + ".";
  if (horizon < 2) {
    throw ConfigError(fmt::format("{}: horizon {} is too short to post-process (needs >= 2 rows)",
                                  path.empty() ? "<root>" : path, horizon));
  }
  if (action_dim < 1) {
    throw ConfigError(
        fmt::format("{}: action_dim {} must be >= 1", path.empty() ? "<root>" : path, action_dim));
  }
  for (size_t i = 0; i < joint_indices.size(); ++i) {
    if (joint_indices[i] >= action_dim) {
      throw ConfigError(fmt::format("{}joint_indices[{}] = {}: out of range for action_dim {}", prefix, i,
                                    joint_indices[i], action_dim));
    }
  }
  if (stitch_steps >= horizon) {
    throw ConfigError(
        fmt::format("{}stitch_steps = {}: must be < horizon {} (the solve needs at least 2 rows)", prefix,
                    stitch_steps, horizon));
  }
  const size_t n = channels(action_dim).size();
  for (const auto& [key, values] :
       {std::pair<const char*, const std::vector<double>*>{"max_velocity", &max_velocity},
        {"max_acceleration", &max_acceleration},
        {"max_jerk", &max_jerk}}) {
    if (values->size() != 1 && values->size() != n) {
      throw ConfigError(fmt::format("{}{}: has {} values; expected 1 (all joints) or {} (one per joint)",
                                    prefix, key, values->size(), n));
    }
  }
}

std::vector<int64_t> CommonPostProcessOptions::channels(int64_t action_dim) const {
  if (!joint_indices.empty()) return joint_indices;
  std::vector<int64_t> all(static_cast<size_t>(std::max<int64_t>(0, action_dim)));
  for (size_t i = 0; i < all.size(); ++i) all[i] = static_cast<int64_t>(i);
  return all;
}

KinematicLimits CommonPostProcessOptions::limits(size_t slot) const {
  auto pick = [slot](const std::vector<double>& v) { return v.size() == 1 ? v[0] : v[slot]; };
  return {pick(max_velocity), pick(max_acceleration), pick(max_jerk)};
}

}  // namespace fluxvla::postprocess
