#include "fluxvla/io/safetensors_checkpoint.h"

#include "test_support.h"

namespace fluxvla::io {
namespace {

namespace fs = std::filesystem;
using testing::TempDir;

class SafetensorsCheckpointTest : public testing::FluxvlaTest {};

NamedArrays weights() {
  NamedArrays t;
  for (int i = 0; i < 5; ++i) {
    std::vector<float> v(16);
    for (int j = 0; j < 16; ++j) v[j] = static_cast<float>(i * 100 + j);
    t.emplace_back("layer" + std::to_string(i) + ".weight", Array::from_vector(v, {4, 4}));
  }
  return t;
}

TEST_F(SafetensorsCheckpointTest, ShardedRoundTripThroughIndexAndDirectory) {
  TempDir dir;
  ShardedWriteOptions options;
  options.max_shard_bytes = 130;  // two 64-byte tensors per shard -> 3 shards
  const fs::path index = write_safetensors_sharded(dir.path(), weights(), options);
  EXPECT_EQ(index.filename(), "model.safetensors.index.json");
  EXPECT_TRUE(fs::exists(dir.path() / "model-00003-of-00003.safetensors"));
  for (const fs::path& p : {index, dir.path()}) {
    const SafetensorsCheckpoint ckpt = SafetensorsCheckpoint::open(p);
    EXPECT_EQ(ckpt.shards().size(), 3u);
    ASSERT_EQ(ckpt.tensor_names().size(), 5u);
    for (const auto& [name, expected] : weights()) EXPECT_TRUE(ckpt.tensor(name).equals(expected)) << name;
    EXPECT_NE(ckpt.shard_of("layer4.weight").find("model-00003-of-00003"), std::string::npos);
    EXPECT_EQ(ckpt.index_metadata_json(), R"({"total_size":320})");
  }
}

TEST_F(SafetensorsCheckpointTest, SingleFileAndDirectoryWithSingleFile) {
  TempDir dir;
  const fs::path single = write_safetensors_sharded(dir.path(), weights());
  EXPECT_EQ(single.filename(), "model.safetensors");
  EXPECT_EQ(SafetensorsCheckpoint::open(dir.path()).tensor_names().size(), 5u);
  EXPECT_EQ(SafetensorsCheckpoint::open(single).shards().size(), 1u);
  FLUXVLA_EXPECT_THROW_WITH(SafetensorsCheckpoint::open(dir.path()).tensor("nope"), InvalidArgument,
                            "'nope'");
}

TEST_F(SafetensorsCheckpointTest, IndexValidation) {
  TempDir dir;
  write_safetensors(dir.path() / "a.safetensors", {{"x", Array::zeros(DType::kFloat32, {2})}});
  write_safetensors(dir.path() / "b.safetensors",
                    {{"x", Array::zeros(DType::kFloat32, {2})}, {"y", Array::zeros(DType::kFloat32, {2})}});
  FLUXVLA_EXPECT_THROW_WITH(SafetensorsCheckpoint::open(dir.write("bad.index.json", "{")), FormatError,
                            "bad.index.json", "not valid JSON");
  FLUXVLA_EXPECT_THROW_WITH(SafetensorsCheckpoint::open(dir.write("nomap.index.json", "{}")), FormatError,
                            "weight_map");
  FLUXVLA_EXPECT_THROW_WITH(
      SafetensorsCheckpoint::open(dir.write("missing.index.json", R"({"weight_map":{"z":"a.safetensors"}})")),
      FormatError, "'z'", "a.safetensors", "does not contain");
  FLUXVLA_EXPECT_THROW_WITH(SafetensorsCheckpoint::open(
                                dir.write("escape.index.json", R"({"weight_map":{"x":"../a.safetensors"}})")),
                            FormatError, "leaves the checkpoint directory");
  FLUXVLA_EXPECT_THROW_WITH(
      SafetensorsCheckpoint::open(dir.write("noshard.index.json", R"({"weight_map":{"x":"c.safetensors"}})")),
      IoError, "c.safetensors", "'x'");
  FLUXVLA_EXPECT_THROW_WITH(
      SafetensorsCheckpoint::open(
          dir.write("dup.index.json", R"({"weight_map":{"x":"a.safetensors","y":"b.safetensors"}})")),
      FormatError, "'x'", "stored in both");
  dir.write("corrupt.safetensors", "12345678");
  FLUXVLA_EXPECT_THROW_WITH(SafetensorsCheckpoint::open(dir.write(
                                "corrupt.index.json", R"({"weight_map":{"x":"corrupt.safetensors"}})")),
                            FormatError, "corrupt.index.json", "corrupt.safetensors");
}

}  // namespace
}  // namespace fluxvla::io
