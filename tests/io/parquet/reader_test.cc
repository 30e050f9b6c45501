#include "fluxvla/io/parquet/reader.h"

#include <fstream>
#include <type_traits>

#include "fluxvla/core/error.h"
#include "fluxvla/core/rng.h"
#include "fluxvla/io/parquet/writer.h"
#include "test_support.h"

namespace fluxvla::io::parquet {
namespace {

class ParquetReaderTest : public testing::FluxvlaTest {
 protected:
  // A small file with every column kind, several pages and two row groups, as bytes. Every value
  // depends on its row group (see the *_at helpers), so a wrong row-group order or a repeated
  // row group reads as different data.
  std::string valid_file() {
    const auto path = dir_.path() / "valid.parquet";
    std::vector<ColumnSpec> specs = {{"v", ColumnSpec::Kind::kList, DType::kFloat32, 4},
                                     {"i", ColumnSpec::Kind::kScalar, DType::kInt64},
                                     {"s", ColumnSpec::Kind::kString},
                                     {"img", ColumnSpec::Kind::kImage}};
    WriterOptions options;
    options.data_page_size = 256;
    ParquetWriter writer(path.string(), specs, options);
    for (int g = 0; g < kGroups; ++g) {
      std::vector<ColumnInput> in(4);
      std::vector<float> v(kRowsPerGroup * 4);
      std::vector<int64_t> idx(kRowsPerGroup);
      for (int r = 0; r < kRowsPerGroup; ++r) {
        for (int k = 0; k < 4; ++k) v[r * 4 + k] = v_at(g, r, k);
        idx[r] = i_at(g, r);
        in[2].strings.push_back(s_at(g, r));
        in[3].strings.push_back(img_bytes_at(g, r));
        in[3].paths.push_back(img_path_at(g, r));
      }
      in[0].values = Array::from_vector(v, {kRowsPerGroup, 4});
      in[1].values = Array::from_vector(idx, {kRowsPerGroup});
      writer.write_row_group(in);
    }
    writer.close();
    std::ifstream f(path, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(f), {});
  }
  static constexpr int kGroups = 2;
  static constexpr int kRowsPerGroup = 40;
  static float v_at(int g, int r, int k) { return static_cast<float>(1000 * g + r * k); }
  static int64_t i_at(int g, int r) { return 100 * g + r % 5; }
  static std::string s_at(int g, int r) {
    return "group " + std::to_string(g) + " task " + std::to_string(r % 3);
  }
  static std::string img_bytes_at(int g, int r) { return std::string(5, static_cast<char>(r + 64 * g)); }
  static std::string img_path_at(int g, int r) { return "g" + std::to_string(g) + "/p" + std::to_string(r); }

  // Expects `read` (rows of the row groups `groups`, concatenated in that order) to hold exactly the
  // values valid_file() wrote into those row groups.
  static void expect_rows_of(const ParquetReader& reader, const std::vector<int>& groups) {
    SCOPED_TRACE(::testing::PrintToString(groups));
    const int64_t rows = kRowsPerGroup * static_cast<int64_t>(groups.size());
    const ColumnData v = reader.read_column("v", groups);
    const ColumnData i = reader.read_column("i", groups);
    const ColumnData s = reader.read_column("s", groups);
    const ColumnData img = reader.read_column("img.bytes", groups);
    const ColumnData img_path = reader.read_column("img.path", groups);
    ASSERT_EQ(v.num_rows, rows);
    const Array values = v.fixed_shape_values();
    ASSERT_EQ(values.shape(), (Shape{rows, 4}));
    ASSERT_EQ(i.num_rows, rows);
    const std::vector<std::string> strings = s.strings(), images = img.strings(), paths = img_path.strings();
    ASSERT_EQ(strings.size(), static_cast<size_t>(rows));
    ASSERT_EQ(images.size(), static_cast<size_t>(rows));
    ASSERT_EQ(paths.size(), static_cast<size_t>(rows));
    const auto v_span = values.span<float>();
    const auto i_span = i.values.span<int64_t>();
    for (size_t p = 0; p < groups.size(); ++p) {
      const int g = groups[p];
      for (int r = 0; r < kRowsPerGroup; ++r) {
        const size_t row = p * kRowsPerGroup + r;
        for (int k = 0; k < 4; ++k) {
          ASSERT_EQ(v_span[row * 4 + k], v_at(g, r, k)) << "v row " << row << " (row group " << g << ")";
        }
        ASSERT_EQ(i_span[row], i_at(g, r)) << "i row " << row << " (row group " << g << ")";
        ASSERT_EQ(strings[row], s_at(g, r)) << "s row " << row;
        ASSERT_EQ(images[row], img_bytes_at(g, r)) << "img.bytes row " << row;
        ASSERT_EQ(paths[row], img_path_at(g, r)) << "img.path row " << row;
      }
    }
  }

  std::string write_bytes(const std::string& name, const std::string& bytes) {
    return dir_.write(name, bytes).string();
  }

  // Opens and reads every column; returns normally or throws fluxvla::Error.
  static void read_everything(const std::string& path) {
    const auto reader = ParquetReader::open(path);
    for (size_t c = 0; c < reader->schema().leaves().size(); ++c) {
      const ColumnData d = reader->read_column(static_cast<int>(c));
      (void)d;
      for (int g = 0; g < reader->num_row_groups(); ++g) reader->inspect_pages(g, static_cast<int>(c));
    }
  }

  testing::TempDir dir_;
};

TEST_F(ParquetReaderTest, NonParquetAndTruncatedFilesAreNamedErrors) {
  FLUXVLA_EXPECT_THROW_WITH(ParquetReader::open((dir_.path() / "missing.parquet").string()), IoError,
                            "missing.parquet", "cannot open");
  const std::string empty = write_bytes("empty.parquet", "");
  FLUXVLA_EXPECT_THROW_WITH(ParquetReader::open(empty), FormatError, "empty.parquet", "not a Parquet file");
  const std::string csv = write_bytes("data.csv", "a,b,c\n1,2,3\n4,5,6\n");
  FLUXVLA_EXPECT_THROW_WITH(ParquetReader::open(csv), FormatError, "data.csv", "no PAR1 magic at the start");
  const std::string bytes = valid_file();
  const std::string unfinalized = write_bytes("unfinalized.parquet", bytes.substr(0, bytes.size() / 2));
  FLUXVLA_EXPECT_THROW_WITH(ParquetReader::open(unfinalized), FormatError, "unfinalized.parquet",
                            "truncated or was never finalized");
}

TEST_F(ParquetReaderTest, EveryTruncationFailsCleanly) {
  const std::string bytes = valid_file();
  for (size_t cut = 0; cut < bytes.size(); cut += 7) {
    const std::string path = write_bytes("cut.parquet", bytes.substr(0, cut));
    EXPECT_THROW(read_everything(path), Error) << "cut at " << cut << " of " << bytes.size();
  }
}

TEST_F(ParquetReaderTest, RandomCorruptionNeverCrashes) {
  // Flipping bytes anywhere must give either the (possibly different) data or a fluxvla::Error
  // naming the file: never a crash, another exception or an out-of-bounds read (run under
  // scripts/test --sanitize to check the latter). Both outcomes must occur.
  FLUXVLA_TEST_SEED_SCOPE(seed, 4242);
  Rng rng(seed);
  const std::string bytes = valid_file();
  const int trials = testing::test_repeat(400);
  int errors = 0, reads = 0;
  for (int trial = 0; trial < trials; ++trial) {
    std::string corrupt = bytes;
    const int flips = static_cast<int>(rng.uniform_int(1, 4));
    for (int f = 0; f < flips; ++f) {
      corrupt[rng.uniform_int(0, corrupt.size() - 1)] = static_cast<char>(rng.uniform_int(0, 255));
    }
    const std::string path = write_bytes("corrupt.parquet", corrupt);
    try {
      read_everything(path);
      ++reads;
    } catch (const Error& e) {
      ++errors;
      EXPECT_NE(std::string(e.what()).find("corrupt.parquet"), std::string::npos)
          << "trial " << trial << ": the error does not name the file: " << e.what();
    }
  }
  EXPECT_GT(errors, trials / 8) << "corruption should usually be detected";
  EXPECT_GT(reads, 0) << "no corrupted file read: the flips never hit bytes a reader may accept";
}

TEST_F(ParquetReaderTest, ErrorsNameFileColumnAndPage) {
  std::string bytes = valid_file();
  // Corrupt the first data page's body of column 'i': find its header via the reader.
  const std::string path = write_bytes("ok.parquet", bytes);
  const auto reader = ParquetReader::open(path);
  const ColumnMetaData& meta = *reader->metadata().row_groups[0].columns[1].meta_data;
  const int64_t start = meta.dictionary_page_offset.value_or(meta.data_page_offset);
  for (int64_t i = start + 2; i < start + meta.total_compressed_size; ++i) bytes[i] = '\x7f';
  const std::string bad = write_bytes("bad_page.parquet", bytes);
  const auto bad_reader = ParquetReader::open(bad);
  FLUXVLA_EXPECT_THROW_WITH(bad_reader->read_column("i"), FormatError, "bad_page.parquet",
                            "column 'i' row group 0", "page 0");
}

TEST_F(ParquetReaderTest, ColumnLookupSuggestsNames) {
  const std::string path = write_bytes("ok.parquet", valid_file());
  const auto reader = ParquetReader::open(path);
  EXPECT_EQ(reader->find_column("v"), 0);
  EXPECT_EQ(reader->find_column("v.list.element"), 0);
  EXPECT_EQ(reader->find_column("img.path"), 4);
  FLUXVLA_EXPECT_THROW_WITH(reader->find_column("img"), FormatError, "'img' has 2 leaf columns");
  FLUXVLA_EXPECT_THROW_WITH(reader->find_column("vv"), FormatError, "no column 'vv'", "did you mean 'v'?",
                            "columns: v.list.element, i, s, img.bytes, img.path");
  FLUXVLA_EXPECT_THROW_WITH(reader->read_column(9), InvalidArgument, "column index 9 out of range");
  FLUXVLA_EXPECT_THROW_WITH(reader->read_column(0, {2}), InvalidArgument, "row group 2 out of range");
}

TEST_F(ParquetReaderTest, RowGroupSelection) {
  const std::string path = write_bytes("ok.parquet", valid_file());
  const auto reader = ParquetReader::open(path);
  ASSERT_EQ(reader->num_row_groups(), kGroups);
  expect_rows_of(*reader, {0, 1});
  // No selection: every row group, in file order.
  EXPECT_TRUE(reader->read_column("v").fixed_shape_values().equals(
      reader->read_column("v", {0, 1}).fixed_shape_values()));
  expect_rows_of(*reader, {0});
  expect_rows_of(*reader, {1});
  expect_rows_of(*reader, {1, 0});  // the caller's order, not the file's
  expect_rows_of(*reader, {1, 1});  // a row group named twice is read twice
}

// The reader owns a file descriptor: a copy would close it twice.
static_assert(!std::is_copy_constructible_v<ParquetReader> && !std::is_copy_assignable_v<ParquetReader>);
static_assert(!std::is_move_constructible_v<ParquetReader> && !std::is_move_assignable_v<ParquetReader>);

}  // namespace
}  // namespace fluxvla::io::parquet
