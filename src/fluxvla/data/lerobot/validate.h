// validate_dataset: checks a whole LeRobot dataset and reports every problem found (not just
// the first): metadata (info.json, episodes, tasks, statistics), every episode's data file
// (present, readable, the declared columns, rows covering the episode, provenance columns,
// 1/fps timestamps), every video (present, readable, codec size equal to the feature, one frame
// within tolerance_s of every timestamp the episode needs), statistics sizes against feature
// shapes. Reads every data file and demuxes every video (no decoding).
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace fluxvla::data::lerobot {

struct ValidationProblem {
  std::string where;  // file (and episode / frame)
  std::string what;
};

struct ValidationReport {
  std::vector<ValidationProblem> problems;
  int64_t episodes_checked = 0;
  int64_t frames_checked = 0;
  int64_t videos_checked = 0;
  bool ok() const { return problems.empty(); }
};

ValidationReport validate_dataset(const std::filesystem::path& root, double tolerance_s = 1e-4);

}  // namespace fluxvla::data::lerobot
