#include "fluxvla/data/pipeline/normalization.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <nlohmann/json.hpp>

#include "fluxvla/core/error.h"
#include "fluxvla/io/atomic_file_writer.h"

namespace fluxvla::data {

namespace {

using nlohmann::json;

constexpr double kEps = 1e-6;
constexpr const char* kFormat = "fluxvla.stats/1";

struct NamedStat {
  const char* name;
  std::vector<double> KeyStats::*member;
};
constexpr NamedStat kStats[] = {{"mean", &KeyStats::mean}, {"std", &KeyStats::std}, {"min", &KeyStats::min},
                                {"max", &KeyStats::max},   {"q01", &KeyStats::q01}, {"q10", &KeyStats::q10},
                                {"q50", &KeyStats::q50},   {"q90", &KeyStats::q90}, {"q99", &KeyStats::q99}};

// The statistics a mode reads: y = 2 (x - lo) / (hi - lo + eps) - 1 for the range modes.
std::pair<const std::vector<double>*, const std::vector<double>*> range_of(NormMode mode, const KeyStats& s) {
  switch (mode) {
    case NormMode::kMinMax: return {&s.min, &s.max};
    case NormMode::kQuantile: return {&s.q01, &s.q99};
    case NormMode::kQuantile10: return {&s.q10, &s.q90};
    case NormMode::kMeanStd: return {&s.mean, &s.std};
    case NormMode::kIdentity: break;
  }
  return {nullptr, nullptr};
}

std::pair<const char*, const char*> range_names(NormMode mode) {
  switch (mode) {
    case NormMode::kMinMax: return {"min", "max"};
    case NormMode::kQuantile: return {"q01", "q99"};
    case NormMode::kQuantile10: return {"q10", "q90"};
    case NormMode::kMeanStd: return {"mean", "std"};
    case NormMode::kIdentity: break;
  }
  return {"", ""};
}

void check_values(const KeyStats& stats, std::span<float> values, const std::vector<bool>& mask,
                  const std::string& where) {
  const int64_t dim = stats.dim();
  if (dim == 0) throw InvalidArgument(fmt::format("{}: statistics are empty", where));
  if (static_cast<int64_t>(values.size()) % dim != 0) {
    throw InvalidArgument(fmt::format("{}: {} values are not a multiple of the statistics' dimension {}",
                                      where, values.size(), dim));
  }
  if (!mask.empty() && static_cast<int64_t>(mask.size()) != dim) {
    throw InvalidArgument(fmt::format("{}: mask has {} entries, the statistics {}", where, mask.size(), dim));
  }
}

template <class Fn>
void apply_elementwise(NormMode mode, const KeyStats& stats, std::span<float> values,
                       const std::vector<bool>& mask, const std::string& where, Fn fn) {
  if (mode == NormMode::kIdentity) return;
  check_values(stats, values, mask, where);
  stats.check_supports(mode, where);
  const auto [a, b] = range_of(mode, stats);
  const size_t dim = static_cast<size_t>(stats.dim());
  for (size_t i = 0; i < values.size(); ++i) {
    const size_t d = i % dim;
    if (!mask.empty() && !mask[d]) continue;
    values[i] = static_cast<float>(fn(static_cast<double>(values[i]), (*a)[d], (*b)[d]));
  }
}

double quantile_linear(const std::vector<double>& sorted, double q) {
  // numpy's default ("linear"): position q (n - 1), interpolate between its neighbours.
  const double pos = q * static_cast<double>(sorted.size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(pos));
  const size_t hi = std::min(lo + 1, sorted.size() - 1);
  const double frac = pos - static_cast<double>(lo);
  return sorted[lo] + (sorted[hi] - sorted[lo]) * frac;
}

json stats_to_json(const KeyStats& s) {
  json j = json::object();
  j["count"] = s.count;
  for (const NamedStat& n : kStats) {
    if (!(s.*n.member).empty()) j[n.name] = s.*n.member;
  }
  return j;
}

KeyStats stats_from_json(const json& j, const std::string& where) {
  if (!j.is_object()) throw FormatError(where + ": expected an object");
  KeyStats s;
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string& name = it.key();
    if (name == "count") {
      if (!it->is_number_integer()) throw FormatError(where + ".count: expected an integer");
      s.count = it->get<int64_t>();
      continue;
    }
    const NamedStat* stat = nullptr;
    for (const NamedStat& n : kStats) {
      if (name == n.name) stat = &n;
    }
    if (stat == nullptr) throw FormatError(fmt::format("{}: unknown statistic '{}'", where, name));
    if (!it->is_array()) throw FormatError(fmt::format("{}.{}: expected a list of numbers", where, name));
    for (const json& v : *it) {
      if (!v.is_number()) throw FormatError(fmt::format("{}.{}: expected a list of numbers", where, name));
      (s.*stat->member).push_back(v.get<double>());
    }
  }
  if (s.mean.empty()) throw FormatError(where + ": 'mean' is required");
  for (const NamedStat& n : kStats) {
    const auto& v = s.*n.member;
    if (!v.empty() && v.size() != s.mean.size()) {
      throw FormatError(
          fmt::format("{}.{}: {} values, 'mean' has {}", where, n.name, v.size(), s.mean.size()));
    }
  }
  return s;
}

}  // namespace

const char* norm_mode_name(NormMode mode) {
  switch (mode) {
    case NormMode::kIdentity: return "identity";
    case NormMode::kMeanStd: return "mean_std";
    case NormMode::kMinMax: return "min_max";
    case NormMode::kQuantile: return "quantile";
    case NormMode::kQuantile10: return "quantile10";
  }
  return "?";
}

void KeyStats::check_supports(NormMode mode, const std::string& where) const {
  if (mode == NormMode::kIdentity) return;
  const auto [a, b] = range_of(mode, *this);
  const auto [na, nb] = range_names(mode);
  for (const auto& [vec, name] : {std::pair{a, na}, std::pair{b, nb}}) {
    if (vec->empty()) {
      throw InvalidArgument(
          fmt::format("{}: normalization '{}' needs the statistic '{}', which the statistics lack", where,
                      norm_mode_name(mode), name));
    }
    if (vec->size() != mean.size()) {
      throw InvalidArgument(fmt::format("{}: statistic '{}' has {} values, 'mean' has {}", where, name,
                                        vec->size(), mean.size()));
    }
  }
}

void NormalizationStats::set(const std::string& group, const std::string& key, KeyStats stats) {
  groups_[group][key] = std::move(stats);
}

bool NormalizationStats::has(const std::string& group, const std::string& key) const {
  auto g = groups_.find(group);
  return g != groups_.end() && g->second.count(key) != 0;
}

const KeyStats& NormalizationStats::get(const std::string& group, const std::string& key) const {
  auto g = groups_.find(group);
  if (g == groups_.end()) {
    throw InvalidArgument(fmt::format("normalization statistics have no group '{}' (groups: {})", group,
                                      fmt::join(groups(), ", ")));
  }
  auto k = g->second.find(key);
  if (k == g->second.end()) {
    throw InvalidArgument(fmt::format("normalization statistics of group '{}' have no key '{}' (keys: {})",
                                      group, key, fmt::join(keys(group), ", ")));
  }
  return k->second;
}

std::vector<std::string> NormalizationStats::groups() const {
  std::vector<std::string> out;
  for (const auto& [name, _] : groups_) out.push_back(name);
  return out;
}

std::vector<std::string> NormalizationStats::keys(const std::string& group) const {
  std::vector<std::string> out;
  auto g = groups_.find(group);
  if (g != groups_.end()) {
    for (const auto& [name, _] : g->second) out.push_back(name);
  }
  return out;
}

void NormalizationStats::add_lerobot(const std::string& group, const lerobot::DatasetStats& stats,
                                     const std::vector<std::string>& keys) {
  for (const auto& [key, fs] : stats) {
    if (!keys.empty() && std::find(keys.begin(), keys.end(), key) == keys.end()) continue;
    if (!fs.has("mean") || !fs.has("std")) continue;
    KeyStats s;
    for (const NamedStat& n : kStats) {
      if (fs.has(n.name)) s.*n.member = fs.get(n.name);
    }
    if (fs.has("count") && !fs.get("count").empty()) s.count = static_cast<int64_t>(fs.get("count")[0]);
    set(group, key, std::move(s));
  }
  for (const std::string& key : keys) {
    if (!has(group, key)) {
      throw InvalidArgument(fmt::format("dataset statistics have no mean/std for '{}'", key));
    }
  }
}

std::string NormalizationStats::to_json() const {
  json groups = json::object();
  for (const auto& [group, keys] : groups_) {
    json g = json::object();
    for (const auto& [key, s] : keys) g[key] = stats_to_json(s);
    groups[group] = std::move(g);
  }
  json root = {{"format", kFormat}, {"groups", std::move(groups)}};
  return root.dump(1) + "\n";
}

NormalizationStats NormalizationStats::from_json(const std::string& text, const std::string& where) {
  json root;
  try {
    root = json::parse(text);
  } catch (const json::exception& e) {
    throw FormatError(fmt::format("{}: not valid JSON: {}", where, e.what()));
  }
  if (!root.is_object() || root.value("format", "") != kFormat) {
    throw FormatError(fmt::format("{}: not a statistics file (expected \"format\": \"{}\")", where, kFormat));
  }
  const auto groups = root.find("groups");
  if (groups == root.end() || !groups->is_object()) throw FormatError(where + ": 'groups' must be an object");
  NormalizationStats out;
  for (auto g = groups->begin(); g != groups->end(); ++g) {
    if (!g->is_object()) throw FormatError(fmt::format("{}: groups.{}: expected an object", where, g.key()));
    for (auto k = g->begin(); k != g->end(); ++k) {
      out.set(g.key(), k.key(),
              stats_from_json(*k, fmt::format("{}: groups.{}.{}", where, g.key(), k.key())));
    }
  }
  return out;
}

void NormalizationStats::save(const std::filesystem::path& path) const {
  io::AtomicFileWriter out(path);
  out.write(to_json());
  out.commit();
}

NormalizationStats NormalizationStats::load(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError(fmt::format("{}: cannot open statistics file", path.string()));
  std::stringstream text;
  text << in.rdbuf();
  return from_json(text.str(), path.string());
}

bool NormalizationStats::operator==(const NormalizationStats& other) const {
  if (groups_.size() != other.groups_.size()) return false;
  for (const auto& [group, keys] : groups_) {
    auto o = other.groups_.find(group);
    if (o == other.groups_.end() || o->second.size() != keys.size()) return false;
    for (const auto& [key, s] : keys) {
      auto ok = o->second.find(key);
      if (ok == o->second.end() || ok->second.count != s.count) return false;
      for (const NamedStat& n : kStats) {
        if (ok->second.*n.member != s.*n.member) return false;
      }
    }
  }
  return true;
}

KeyStats compute_key_stats(std::span<const double> values, int64_t rows, int64_t dim) {
  if (rows <= 0 || dim <= 0 || static_cast<int64_t>(values.size()) != rows * dim) {
    throw InvalidArgument(
        fmt::format("compute_key_stats: {} values for {} rows of {}", values.size(), rows, dim));
  }
  KeyStats s;
  s.count = rows;
  std::vector<double> column(static_cast<size_t>(rows));
  for (int64_t d = 0; d < dim; ++d) {
    double sum = 0;
    for (int64_t r = 0; r < rows; ++r) {
      column[r] = values[r * dim + d];
      sum += column[r];
    }
    const double mean = sum / static_cast<double>(rows);
    double sq = 0;  // two-pass variance: exact for the data, no cancellation
    for (double v : column) sq += (v - mean) * (v - mean);
    std::sort(column.begin(), column.end());
    s.mean.push_back(mean);
    s.std.push_back(std::sqrt(sq / static_cast<double>(rows)));
    s.min.push_back(column.front());
    s.max.push_back(column.back());
    s.q01.push_back(quantile_linear(column, 0.01));
    s.q10.push_back(quantile_linear(column, 0.10));
    s.q50.push_back(quantile_linear(column, 0.50));
    s.q90.push_back(quantile_linear(column, 0.90));
    s.q99.push_back(quantile_linear(column, 0.99));
  }
  return s;
}

void normalize(NormMode mode, const KeyStats& stats, std::span<float> values, const std::vector<bool>& mask,
               const std::string& where) {
  if (mode == NormMode::kMeanStd) {
    apply_elementwise(mode, stats, values, mask, where,
                      [](double x, double mean, double std) { return (x - mean) / (std + kEps); });
  } else {
    apply_elementwise(mode, stats, values, mask, where,
                      [](double x, double lo, double hi) { return 2.0 * (x - lo) / (hi - lo + kEps) - 1.0; });
  }
}

void denormalize(NormMode mode, const KeyStats& stats, std::span<float> values, const std::vector<bool>& mask,
                 const std::string& where) {
  if (mode == NormMode::kMeanStd) {
    apply_elementwise(mode, stats, values, mask, where,
                      [](double y, double mean, double std) { return y * (std + kEps) + mean; });
  } else {
    apply_elementwise(mode, stats, values, mask, where,
                      [](double y, double lo, double hi) { return (y + 1.0) * 0.5 * (hi - lo + kEps) + lo; });
  }
}

}  // namespace fluxvla::data
