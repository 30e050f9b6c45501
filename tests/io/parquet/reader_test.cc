#include "fluxvla/io/parquet/reader.h"

#include <fstream>

#include "fluxvla/core/error.h"
#include "fluxvla/core/rng.h"
#include "fluxvla/io/parquet/writer.h"
#include "test_support.h"

namespace fluxvla::io::parquet {
namespace {

class ParquetReaderTest : public testing::FluxvlaTest {
 protected:
  // A small file with every column kind, several pages and two row groups, as bytes.
  std::string valid_file() {
    const auto path = dir_.path() / "valid.parquet";
    std::vector<ColumnSpec> specs = {{"v", ColumnSpec::Kind::kList, DType::kFloat32, 4},
                                     {"i", ColumnSpec::Kind::kScalar, DType::kInt64},
                                     {"s", ColumnSpec::Kind::kString},
                                     {"img", ColumnSpec::Kind::kImage}};
    WriterOptions options;
    options.data_page_size = 256;
    ParquetWriter writer(path.string(), specs, options);
    for (int g = 0; g < 2; ++g) {
      std::vector<ColumnInput> in(4);
      std::vector<float> v(40 * 4);
      std::vector<int64_t> idx(40);
      for (int r = 0; r < 40; ++r) {
        for (int k = 0; k < 4; ++k) v[r * 4 + k] = static_cast<float>(r * k);
        idx[r] = r % 5;
        in[2].strings.push_back("task " + std::to_string(r % 3));
        in[3].strings.push_back(std::string(5, static_cast<char>(r)));
        in[3].paths.push_back("p" + std::to_string(r));
      }
      in[0].values = Array::from_vector(v, {40, 4});
      in[1].values = Array::from_vector(idx, {40});
      writer.write_row_group(in);
    }
    writer.close();
    std::ifstream f(path, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(f), {});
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
  // Flipping bytes anywhere must give either the (possibly different) data or a fluxvla::Error:
  // never a crash or an out-of-bounds read (run under scripts/test --sanitize to check the latter).
  const uint64_t seed = 4242;
  Rng rng(seed);
  const std::string bytes = valid_file();
  int errors = 0;
  for (int trial = 0; trial < 400; ++trial) {
    std::string corrupt = bytes;
    const int flips = static_cast<int>(rng.uniform_int(1, 4));
    for (int f = 0; f < flips; ++f) {
      corrupt[rng.uniform_int(0, corrupt.size() - 1)] = static_cast<char>(rng.uniform_int(0, 255));
    }
    const std::string path = write_bytes("corrupt.parquet", corrupt);
    try {
      read_everything(path);
    } catch (const Error&) {
      ++errors;
    }
  }
  EXPECT_GT(errors, 50) << "seed " << seed << ": corruption should usually be detected";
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
  const ColumnData second = reader->read_column("v", {1});
  EXPECT_EQ(second.num_rows, 40);
  const ColumnData both = reader->read_column("v", {1, 0});
  EXPECT_EQ(both.num_rows, 80);
  EXPECT_EQ(both.fixed_shape_values().shape(), (Shape{80, 4}));
}

}  // namespace
}  // namespace fluxvla::io::parquet
