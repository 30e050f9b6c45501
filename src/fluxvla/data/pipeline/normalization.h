// Normalization statistics and the normalization formulas of state and action (DESIGN.md
// section 5). One NormalizationStats object is computed (or read) once per run, saved as
// stats.json in the run directory and the artifact, and drives normalize and denormalize
// everywhere, at training and at inference time alike.
//
// Statistics are grouped: group -> key -> KeyStats. A group is a normalization group (a set of
// datasets sharing statistics; samples carry theirs as `source`). Each statistic is a vector
// with one entry per element of the key's per-frame shape (flattened).
//
// Formulas, per element, with eps = 1e-6 (the original FluxVLA's training formulas; no clipping
// unless the transform asks for it, and then at training and inference time alike):
//   mean_std    y = (x - mean) / (std + eps)
//   min_max     y = 2 (x - min) / (max - min + eps) - 1
//   quantile    y = 2 (x - q01) / (q99 - q01 + eps) - 1
//   quantile10  y = 2 (x - q10) / (q90 - q10 + eps) - 1
//   identity    y = x
// denormalize is the exact algebraic inverse of each (x = y (std + eps) + mean, ...). A mask
// (one bool per element, true = normalize) leaves the other elements untouched in both
// directions (e.g. grippers kept absolute).
// Thread-safety: const methods are safe concurrently.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <span>
#include <string>
#include <vector>

#include "fluxvla/core/array.h"
#include "fluxvla/data/lerobot/stats.h"

namespace fluxvla::data {

enum class NormMode { kIdentity, kMeanStd, kMinMax, kQuantile, kQuantile10 };

const char* norm_mode_name(NormMode mode);

struct KeyStats {
  int64_t count = 0;  // frames the statistics were computed over
  std::vector<double> mean, std, min, max, q01, q10, q50, q90, q99;

  int64_t dim() const { return static_cast<int64_t>(mean.size()); }
  // Throws InvalidArgument naming `where` and the statistic when `mode` needs one that is
  // missing or has the wrong length.
  void check_supports(NormMode mode, const std::string& where) const;
};

class NormalizationStats {
 public:
  void set(const std::string& group, const std::string& key, KeyStats stats);
  bool has(const std::string& group, const std::string& key) const;
  // Throws InvalidArgument naming group and key and listing what exists.
  const KeyStats& get(const std::string& group, const std::string& key) const;
  std::vector<std::string> groups() const;
  std::vector<std::string> keys(const std::string& group) const;
  bool empty() const { return groups_.empty(); }

  // Adds the numeric features of LeRobot metadata statistics (`keys`; all numeric ones when
  // empty) as `group`. Quantiles are taken when present.
  void add_lerobot(const std::string& group, const lerobot::DatasetStats& stats,
                   const std::vector<std::string>& keys = {});

  // JSON: {"format": "fluxvla.stats/1", "groups": {group: {key: {"count": n, "mean": [...], ...}}}}.
  std::string to_json() const;
  static NormalizationStats from_json(const std::string& text, const std::string& where);
  // save() writes atomically (temporary name, fsync, rename).
  void save(const std::filesystem::path& path) const;
  static NormalizationStats load(const std::filesystem::path& path);

  bool operator==(const NormalizationStats& other) const;

 private:
  std::map<std::string, std::map<std::string, KeyStats>> groups_;
};

// Exact statistics of rows x dim values (row-major, float64): mean, population std, min, max,
// and the quantiles with numpy's default linear interpolation.
KeyStats compute_key_stats(std::span<const double> values, int64_t rows, int64_t dim);

// In place on `values` (a multiple of stats.dim() elements: any leading time/batch axes).
// `mask` is empty (all elements) or has stats.dim() entries. Throws InvalidArgument on a size
// mismatch or missing statistics, naming `where`.
void normalize(NormMode mode, const KeyStats& stats, std::span<float> values, const std::vector<bool>& mask,
               const std::string& where);
void denormalize(NormMode mode, const KeyStats& stats, std::span<float> values, const std::vector<bool>& mask,
                 const std::string& where);

}  // namespace fluxvla::data
