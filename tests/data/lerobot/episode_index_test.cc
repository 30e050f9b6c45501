#include "fluxvla/data/lerobot/episode_index.h"

#include "fluxvla/core/error.h"
#include "test_support.h"

namespace fluxvla::data::lerobot {
namespace {

class EpisodeIndexTest : public testing::FluxvlaTest {
 protected:
  void write_v21(const std::string& episodes, int64_t total_frames = 15) {
    dir_.write("meta/info.json",
               fmt::format(R"({{"codebase_version": "v2.1", "total_episodes": 2, "total_frames": {},
      "total_tasks": 1, "chunks_size": 1, "fps": 10,
      "data_path": "data/chunk-{{episode_chunk:03d}}/episode_{{episode_index:06d}}.parquet",
      "features": {{"action": {{"dtype": "float32", "shape": [2], "names": null}}}}}})",
                           total_frames));
    dir_.write("meta/tasks.jsonl", R"({"task_index": 0, "task": "t"})"
                                   "\n");
    dir_.write("meta/episodes.jsonl", episodes);
  }
  testing::TempDir dir_;
};

TEST_F(EpisodeIndexTest, V21RangesFilesAndLookup) {
  write_v21(
      "{\"episode_index\": 1, \"tasks\": [\"t\"], \"length\": 5}\n{\"episode_index\": 0, \"tasks\": [\"t\"], "
      "\"length\": 10}\n");
  const DatasetInfo info = DatasetInfo::load(dir_.path());
  const EpisodeIndex index = EpisodeIndex::load(dir_.path(), info);
  ASSERT_EQ(index.episodes().size(), 2u);
  EXPECT_EQ(index.episode(1).from_index, 10);
  EXPECT_EQ(index.episode(1).data_file, "data/chunk-001/episode_000001.parquet");  // chunks_size 1
  int64_t frame = -1;
  EXPECT_EQ(index.episode_of_frame(9, &frame).episode_index, 0);
  EXPECT_EQ(frame, 9);
  EXPECT_EQ(index.episode_of_frame(10, &frame).episode_index, 1);
  EXPECT_EQ(frame, 0);
  FLUXVLA_EXPECT_THROW_WITH(index.episode_of_frame(15, &frame), InvalidArgument,
                            "frame index 15 out of range [0, 15)");
  FLUXVLA_EXPECT_THROW_WITH(index.episode(7), InvalidArgument, "no episode 7", "2 episodes");
}

TEST_F(EpisodeIndexTest, InconsistentMetadataIsNamed) {
  write_v21("{\"episode_index\": 0, \"length\": 10}\n{\"episode_index\": 0, \"length\": 5}\n");
  FLUXVLA_EXPECT_THROW_WITH(EpisodeIndex::load(dir_.path(), DatasetInfo::load(dir_.path())), FormatError,
                            "episode 0 is listed twice");
  write_v21("{\"episode_index\": 0, \"length\": 10}\n{\"episode_index\": 1, \"length\": 5}\n", 99);
  FLUXVLA_EXPECT_THROW_WITH(EpisodeIndex::load(dir_.path(), DatasetInfo::load(dir_.path())), FormatError,
                            "total_frames is 99", "hold 15");
  write_v21("{\"episode_index\": 0, \"length\": 0}\n");
  FLUXVLA_EXPECT_THROW_WITH(EpisodeIndex::load(dir_.path(), DatasetInfo::load(dir_.path())), FormatError,
                            "episodes.jsonl:1", "length 0");
}

}  // namespace
}  // namespace fluxvla::data::lerobot
