// Dataset format conversion and statistics recomputation.
//
// convert_dataset(src, dst, to): v2.1 -> v3.0 is lossless — data files and videos are copied
// byte for byte (one episode per v3.0 file), tasks and per-episode statistics carried over, the
// v3.0 stats.json aggregated from them (v2.1 has no quantiles, so neither has the result).
// v3.0 -> v2.1 works when every episode has its own data file and videos (our writer's layout
// when each episode reaches the size limits, or a v2.1 -> v3.0 conversion); a v3.0 dataset that
// packs episodes into shared files (LeRobot's and our writer's default) is refused with the
// first shared file named (splitting files is not implemented). Per-episode statistics come
// from the v3.0 episode table's stats/ columns when present (cameras included), else they are
// recomputed from the data (numeric features only).
// recompute_stats: exact statistics of every numeric feature from the data (per episode, then
// pooled), with quantiles for v3.0; cameras are not recomputed (that needs every frame decoded).
#pragma once

#include <filesystem>

#include "fluxvla/data/lerobot/info.h"
#include "fluxvla/data/lerobot/stats.h"

namespace fluxvla::data::lerobot {

class LeRobotDataset;

void convert_dataset(const std::filesystem::path& src, const std::filesystem::path& dst, FormatVersion to);

DatasetStats recompute_stats(LeRobotDataset& dataset);

}  // namespace fluxvla::data::lerobot
