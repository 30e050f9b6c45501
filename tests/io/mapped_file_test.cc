#include "fluxvla/io/mapped_file.h"

#include "test_support.h"

namespace fluxvla::io {
namespace {

using testing::TempDir;

class MappedFileTest : public testing::FluxvlaTest {};

TEST_F(MappedFileTest, MapsBytesAndEmptyFiles) {
  TempDir dir;
  const auto file = MappedFile::open(dir.write("a.bin", "abc"));
  ASSERT_EQ(file->size(), 3u);
  EXPECT_EQ(std::string(reinterpret_cast<const char*>(file->data()), 3), "abc");
  const auto empty = MappedFile::open(dir.write("e.bin", ""));
  EXPECT_EQ(empty->size(), 0u);
  EXPECT_EQ(empty->data(), nullptr);
}

TEST_F(MappedFileTest, ErrorsNameThePath) {
  TempDir dir;
  FLUXVLA_EXPECT_THROW_WITH(MappedFile::open(dir.path() / "missing.bin"), IoError, "missing.bin",
                            "No such file");
  FLUXVLA_EXPECT_THROW_WITH(MappedFile::open(dir.path()), IoError, "not a regular file");
}

}  // namespace
}  // namespace fluxvla::io
