// Checkpoint folder protocol, metrics files and the artifact manifest (no libtorch).
#include <fstream>

#include "fluxvla/core/error.h"
#include "fluxvla/train/artifact_manifest.h"
#include "fluxvla/train/checkpoint_store.h"
#include "fluxvla/train/metrics_log.h"
#include "test_support.h"

namespace fluxvla::train {
namespace {

class TrainStoreTest : public testing::FluxvlaTest {};

void write_file(const std::filesystem::path& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

TEST_F(TrainStoreTest, CheckpointsPublishAtomicallyKeepTheLastKAndNameTheLatest) {
  testing::TempDir dir;
  CheckpointStore store(dir.path() / "checkpoints", 2);
  EXPECT_FALSE(store.latest().has_value());
  for (int64_t step : {100, 200, 300}) {
    const auto staging = store.begin(step);
    write_file(staging / "model.safetensors", "weights " + std::to_string(step));
    EXPECT_FALSE(store.latest() && store.latest()->filename() == CheckpointStore::folder_name(step));
    const auto published = store.commit(staging);
    EXPECT_EQ(published.filename(), CheckpointStore::folder_name(step));
  }
  ASSERT_TRUE(store.latest().has_value());
  EXPECT_EQ(store.latest()->filename(), "step-00000300");
  const auto all = store.list();
  ASSERT_EQ(all.size(), 2u);  // step 100 pruned
  EXPECT_EQ(all[0].first, 200);
  // A crashed writer's staging folder is invisible to readers and removed by the next begin().
  const auto crashed = store.begin(400);
  write_file(crashed / "model.safetensors", "partial");
  EXPECT_EQ(store.latest()->filename(), "step-00000300");
  EXPECT_EQ(store.list().size(), 2u);
  const auto fresh = store.begin(400);
  EXPECT_FALSE(std::filesystem::exists(fresh / "model.safetensors"));  // the partial file is gone
  // `latest` naming a missing folder is an error, not a silent restart.
  write_file(dir.path() / "checkpoints" / "latest", "step-00009999\n");
  FLUXVLA_EXPECT_THROW_WITH(store.latest(), FormatError, "step-00009999");
  FLUXVLA_EXPECT_THROW_WITH(CheckpointStore(dir.path() / "x", 0), InvalidArgument, "keep_last");
}

TEST_F(TrainStoreTest, MetricsJsonlAppendsAndSkipsAPartialLastLine) {
  testing::TempDir dir;
  {
    MetricsLog log(dir.path(), /*tensorboard=*/true);
    log.log(1, {{"loss", 2.5}, {"lr", 1e-4}});
    log.log(2, {{"loss", std::nan("")}});
    EXPECT_TRUE(std::filesystem::exists(log.events_path()));
  }
  {
    std::ofstream(dir.path() / "metrics.jsonl", std::ios::app) << "{\"step\": 3, \"lo";  // killed mid-line
  }
  const auto rows = read_metrics_jsonl(dir.path() / "metrics.jsonl");
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[0].at("loss"), 2.5);
  EXPECT_TRUE(std::isnan(rows[1].at("loss")));
}

TEST_F(TrainStoreTest, Crc32cMatchesTheKnownCheckValue) {
  // CRC-32C check value of "123456789" (RFC 3720 / the Castagnoli catalogue): 0xE3069283.
  EXPECT_EQ(crc32c("123456789", 9), 0xE3069283u);
}

TEST_F(TrainStoreTest, ManifestDetectsMissingModifiedAndAddedFiles) {
  testing::TempDir dir;
  const auto art = dir.path() / "artifact";
  std::filesystem::create_directories(art / "tokenizer");
  write_file(art / "model.safetensors", "weights");
  write_file(art / "stats.json", "{}");
  write_file(art / "tokenizer" / "tokenizer.json", "{}");
  ArtifactManifest m;
  m.model_type = "Tiny";
  m.info = {{"action_dim", 14}};
  write_manifest(art, m);
  const ArtifactManifest back = verify_artifact(art);
  EXPECT_EQ(back.model_type, "Tiny");
  EXPECT_EQ(back.files.size(), 3u);
  EXPECT_EQ(back.files.at("model.safetensors").sha256, sha256_file(art / "model.safetensors"));
  EXPECT_EQ(back.files.at("model.safetensors").bytes, 7);
  write_file(art / "stats.json", "{ }");
  FLUXVLA_EXPECT_THROW_WITH(verify_artifact(art), FormatError, "'stats.json' has 3 bytes");
  write_file(art / "stats.json", "[]");
  FLUXVLA_EXPECT_THROW_WITH(verify_artifact(art), FormatError, "'stats.json' SHA-256");
  write_file(art / "stats.json", "{}");
  std::filesystem::remove(art / "tokenizer" / "tokenizer.json");
  FLUXVLA_EXPECT_THROW_WITH(verify_artifact(art), FormatError, "'tokenizer/tokenizer.json'", "missing");
  write_file(art / "tokenizer" / "tokenizer.json", "{}");
  write_file(art / "extra.bin", "x");
  FLUXVLA_EXPECT_THROW_WITH(verify_artifact(art), FormatError, "'extra.bin' is not listed");
  std::filesystem::remove(art / "manifest.json");
  FLUXVLA_EXPECT_THROW_WITH(verify_artifact(art), FormatError, "manifest.json: missing");
}

TEST_F(TrainStoreTest, Sha256MatchesTheKnownDigestOfAbc) {
  testing::TempDir dir;
  write_file(dir.path() / "abc", "abc");
  EXPECT_EQ(sha256_file(dir.path() / "abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
}

}  // namespace
}  // namespace fluxvla::train
