#include "fluxvla/data/lerobot/info.h"

#include <nlohmann/json.hpp>

#include "fluxvla/core/error.h"
#include "test_support.h"

namespace fluxvla::data::lerobot {
namespace {

class LeRobotInfoTest : public testing::FluxvlaTest {};

nlohmann::ordered_json minimal() {
  return nlohmann::ordered_json::parse(R"({
    "codebase_version": "v2.1", "robot_type": null, "total_episodes": 1, "total_frames": 10, "total_tasks": 1,
    "chunks_size": 1000, "fps": 30,
    "data_path": "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
    "video_path": "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4",
    "features": {
      "observation.images.cam": {"dtype": "video", "shape": [3, 240, 320], "names": null},
      "observation.state": {"dtype": "float32", "shape": [14], "names": {"motors": ["a", "b"]}},
      "action": {"dtype": "float32", "shape": [14], "names": ["x"]}
    }})");
}

TEST_F(LeRobotInfoTest, ParsesFeaturesInOrderWithCameraLayout) {
  const DatasetInfo info = DatasetInfo::parse(minimal(), "meta/info.json");
  EXPECT_EQ(info.version, FormatVersion::kV21);
  ASSERT_EQ(info.features.size(), 3u);
  EXPECT_EQ(info.features[0].key, "observation.images.cam");
  EXPECT_TRUE(info.features[0].channels_first);  // [3, 240, 320] without names
  EXPECT_EQ(info.features[0].height(), 240);
  EXPECT_EQ(info.features[0].width(), 320);
  EXPECT_EQ(info.features[1].names, (std::vector<std::string>{"a", "b"}));
  EXPECT_EQ(info.feature("action").numeric_dtype(), DType::kFloat32);
  EXPECT_EQ(info.video_keys(), (std::vector<std::string>{"observation.images.cam"}));
  FLUXVLA_EXPECT_THROW_WITH(info.feature("actions"), FormatError, "no feature 'actions'",
                            "did you mean 'action'?");
}

TEST_F(LeRobotInfoTest, ErrorsNameTheKey) {
  auto j = minimal();
  j.erase("fps");
  FLUXVLA_EXPECT_THROW_WITH(DatasetInfo::parse(j, "ds/meta/info.json"), FormatError, "ds/meta/info.json: fps",
                            "missing");
  j = minimal();
  j["features"]["action"]["shape"] = "14";
  FLUXVLA_EXPECT_THROW_WITH(DatasetInfo::parse(j, "f"), FormatError, "features.action.shape", "list of ints");
  j = minimal();
  j["codebase_version"] = "v2.0";
  FLUXVLA_EXPECT_THROW_WITH(DatasetInfo::parse(j, "f"), FormatError, "v2.0", "convert to v2.1");
  j = minimal();
  j.erase("video_path");
  FLUXVLA_EXPECT_THROW_WITH(DatasetInfo::parse(j, "f"), FormatError, "video_path", "video features");
  j = minimal();
  j["features"]["observation.images.cam"]["shape"] = {240, 320};
  FLUXVLA_EXPECT_THROW_WITH(DatasetInfo::parse(j, "f"), FormatError, "camera feature needs 3 dimensions");
}

TEST_F(LeRobotInfoTest, ExpandsPythonFormatTemplates) {
  EXPECT_EQ(expand_template("data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet", {},
                            {{"episode_chunk", 2}, {"episode_index", 2041}}, "t"),
            "data/chunk-002/episode_002041.parquet");
  EXPECT_EQ(expand_template("videos/{video_key}/file-{file_index}.mp4", {{"video_key", "top"}},
                            {{"file_index", 7}}, "t"),
            "videos/top/file-7.mp4");
  FLUXVLA_EXPECT_THROW_WITH(expand_template("a/{nope:03d}", {}, {}, "meta/info.json: data_path"), FormatError,
                            "meta/info.json: data_path", "unknown placeholder '{nope}'");
  FLUXVLA_EXPECT_THROW_WITH(expand_template("a/{x:>5}", {}, {{"x", 1}}, "t"), FormatError,
                            "unsupported format");
  FLUXVLA_EXPECT_THROW_WITH(expand_template("a/{x", {}, {{"x", 1}}, "t"), FormatError, "unbalanced");
}

}  // namespace
}  // namespace fluxvla::data::lerobot
