#include "fluxvla/io/parquet/writer.h"

#include <filesystem>
#include <nlohmann/json.hpp>

#include "fluxvla/core/error.h"
#include "fluxvla/io/parquet/reader.h"
#include "test_support.h"

namespace fluxvla::io::parquet {
namespace {

class ParquetWriterTest : public testing::FluxvlaTest {
 protected:
  testing::TempDir dir_;
};

std::vector<ColumnSpec> lerobot_like_specs() {
  return {
      {"observation.state", ColumnSpec::Kind::kList, DType::kFloat32, 14},
      {"action", ColumnSpec::Kind::kList, DType::kFloat32, 14},
      {"timestamp", ColumnSpec::Kind::kScalar, DType::kFloat32},
      {"episode_index", ColumnSpec::Kind::kScalar, DType::kInt64},
      {"task", ColumnSpec::Kind::kString},
      {"next.done", ColumnSpec::Kind::kScalar, DType::kBool},
      {"observation.images.top", ColumnSpec::Kind::kImage},
  };
}

std::vector<ColumnInput> lerobot_like_inputs(int64_t rows, int64_t first_row) {
  std::vector<ColumnInput> in(7);
  std::vector<float> state(rows * 14), action(rows * 14), ts(rows);
  std::vector<int64_t> episode(rows);
  std::vector<bool> done(rows);
  for (int64_t r = 0; r < rows; ++r) {
    for (int k = 0; k < 14; ++k) {
      state[r * 14 + k] = static_cast<float>(first_row + r) + k * 0.01f;
      action[r * 14 + k] = -state[r * 14 + k];
    }
    ts[r] = static_cast<float>(r) / 30.0f;
    episode[r] = (first_row + r) / 50;
    done[r] = r == rows - 1;
    in[4].strings.push_back("pick the cube " + std::to_string(episode[r] % 3));
    in[6].strings.push_back(std::string("\x89PNG", 4) + std::to_string(r));
    in[6].paths.push_back("frame_" + std::to_string(r) + ".png");
  }
  in[0].values = Array::from_vector(state, {rows, 14});
  in[1].values = Array::from_vector(action, {rows, 14});
  in[2].values = Array::from_vector(ts, {rows});
  in[3].values = Array::from_vector(episode, {rows});
  in[5].values = Array::from_bools(done, {rows});
  return in;
}

TEST_F(ParquetWriterTest, WritesWhatTheReaderReadsBack) {
  const auto path = dir_.path() / "episode.parquet";
  WriterOptions options;
  options.data_page_size = 2048;  // many pages
  options.key_value_metadata.push_back(
      {"huggingface", ParquetWriter::huggingface_metadata(lerobot_like_specs())});
  ParquetWriter writer(path.string(), lerobot_like_specs(), options);
  writer.write_row_group(lerobot_like_inputs(120, 0));
  writer.write_row_group(lerobot_like_inputs(80, 120));
  writer.close();

  const auto reader = ParquetReader::open(path.string());
  EXPECT_EQ(reader->num_rows(), 200);
  EXPECT_EQ(reader->num_row_groups(), 2);
  const Array state = reader->read_column("observation.state").fixed_shape_values();
  ASSERT_EQ(state.shape(), (Shape{200, 14}));
  EXPECT_FLOAT_EQ((state.at<float>({150, 3})), 150.03f);
  const ColumnData episode = reader->read_column("episode_index");
  EXPECT_EQ(episode.values.span<int64_t>()[199], 3);
  EXPECT_FALSE(episode.validity.has_value());
  EXPECT_EQ(reader->read_column("task").strings()[60], "pick the cube 1");
  EXPECT_TRUE(reader->read_column("next.done").values.span<bool>()[119]);
  EXPECT_EQ(reader->read_column("observation.images.top.path").strings()[5], "frame_5.png");
  EXPECT_EQ(reader->read_column(0, {1}).num_rows, 80);
  const auto hf = nlohmann::json::parse(*reader->key_value("huggingface"));
  EXPECT_EQ(hf["info"]["features"]["action"]["length"], 14);
  EXPECT_EQ(hf["info"]["features"]["action"]["_type"], "Sequence");
  // Low-cardinality columns are dictionary encoded; statistics are present.
  const auto pages = reader->inspect_pages(0, reader->find_column("episode_index"));
  EXPECT_EQ(pages.page_types.front(), "DICTIONARY_PAGE");
  const Statistics* stats = reader->statistics(1, reader->find_column("episode_index"));
  ASSERT_NE(stats, nullptr);
  int64_t min_episode;
  std::memcpy(&min_episode, stats->min_value->data(), 8);
  EXPECT_EQ(min_episode, 2);
}

TEST_F(ParquetWriterTest, NullsAndRaggedLists) {
  const auto path = dir_.path() / "nulls.parquet";
  std::vector<ColumnSpec> specs = {{"x", ColumnSpec::Kind::kScalar, DType::kInt16},
                                   {"ragged", ColumnSpec::Kind::kList, DType::kFloat64}};
  ParquetWriter writer(path.string(), specs);
  std::vector<ColumnInput> in(2);
  in[0].values = Array::from_vector<int16_t>({1, 2, 3, 4}, {4});
  in[0].validity = Array::from_bools({true, false, true, true}, {4});
  in[1].values = Array::from_vector<double>({1, 2, 3}, {3});
  in[1].offsets = Array::from_vector<int64_t>({0, 2, 2, 2, 3}, {5});
  in[1].validity = Array::from_bools({true, true, false, true}, {4});
  writer.write_row_group(in);
  writer.close();
  const auto reader = ParquetReader::open(path.string());
  const ColumnData x = reader->read_column("x");
  ASSERT_TRUE(x.validity.has_value());
  EXPECT_FALSE(x.validity->span<bool>()[1]);
  EXPECT_EQ(x.values.span<int16_t>()[3], 4);
  const ColumnData r = reader->read_column("ragged");
  EXPECT_EQ(r.list_offsets[0].span<int64_t>()[4], 3);
  ASSERT_TRUE(r.list_validity[0].has_value());
  EXPECT_FALSE(r.list_validity[0]->span<bool>()[2]);
  FLUXVLA_EXPECT_THROW_WITH(r.fixed_shape_values(), FormatError, "ragged", "null");
}

TEST_F(ParquetWriterTest, NothingAppearsUnderTheFinalNameUntilClose) {
  const auto path = dir_.path() / "atomic.parquet";
  {
    ParquetWriter writer(path.string(), lerobot_like_specs());
    writer.write_row_group(lerobot_like_inputs(10, 0));
    EXPECT_FALSE(std::filesystem::exists(path));
    // Destroyed without close(): as after a crash or an exception, no file appears.
  }
  EXPECT_FALSE(std::filesystem::exists(path));
  EXPECT_TRUE(std::filesystem::is_empty(dir_.path()));
}

TEST_F(ParquetWriterTest, BadInputsNameTheColumn) {
  const auto path = dir_.path() / "bad.parquet";
  ParquetWriter writer(path.string(), lerobot_like_specs());
  auto in = lerobot_like_inputs(10, 0);
  in[2].values = Array::zeros(DType::kFloat64, {10});
  FLUXVLA_EXPECT_THROW_WITH(writer.write_row_group(in), InvalidArgument, "'timestamp'",
                            "expected float32[10]");
  FLUXVLA_EXPECT_THROW_WITH(writer.write_row_group(in), InvalidArgument, "an earlier write failed");
  FLUXVLA_EXPECT_THROW_WITH(writer.close(), InvalidArgument, "not finalizing");
  ParquetWriter w2((dir_.path() / "b2.parquet").string(), lerobot_like_specs());
  auto short_rows = lerobot_like_inputs(10, 0);
  short_rows[3].values = Array::zeros(DType::kInt64, {9});
  FLUXVLA_EXPECT_THROW_WITH(w2.write_row_group(short_rows), InvalidArgument, "'episode_index' has 9 rows");
  ParquetWriter w3((dir_.path() / "b3.parquet").string(), lerobot_like_specs());
  auto wrong_len = lerobot_like_inputs(10, 0);
  wrong_len[0].values = Array::zeros(DType::kFloat32, {10, 13});
  FLUXVLA_EXPECT_THROW_WITH(w3.write_row_group(wrong_len), InvalidArgument, "'observation.state'",
                            "[10, 14]");
  FLUXVLA_EXPECT_THROW_WITH(ParquetWriter((dir_.path() / "b4.parquet").string(),
                                          {{"a", ColumnSpec::Kind::kScalar, DType::kBFloat16}}),
                            InvalidArgument, "bfloat16");
  FLUXVLA_EXPECT_THROW_WITH(
      ParquetWriter((dir_.path() / "b5.parquet").string(),
                    {{"a", ColumnSpec::Kind::kString}, {"a", ColumnSpec::Kind::kString}}),
      InvalidArgument, "repeated");
}

}  // namespace
}  // namespace fluxvla::io::parquet
