#include "fluxvla/io/atomic_file_writer.h"

#include <fstream>
#include <sstream>

#include "test_support.h"

namespace fluxvla::io {
namespace {

namespace fs = std::filesystem;
using testing::TempDir;

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

class AtomicFileWriterTest : public testing::FluxvlaTest {};

TEST_F(AtomicFileWriterTest, CommitPublishesAndLeavesNoTemporary) {
  TempDir dir;
  const fs::path target = dir.path() / "out.bin";
  {
    AtomicFileWriter out(target);
    out.write(std::string_view("hello "));
    out.write(std::string_view("world"));
    EXPECT_FALSE(fs::exists(target));
    out.commit();
  }
  EXPECT_EQ(slurp(target), "hello world");
  int entries = 0;
  for (const auto& e : fs::directory_iterator(dir.path())) {
    (void)e;
    ++entries;
  }
  EXPECT_EQ(entries, 1);
}

TEST_F(AtomicFileWriterTest, AbandonedWriterKeepsTheOldFile) {
  TempDir dir;
  const fs::path target = dir.write("out.bin", "old");
  {
    AtomicFileWriter out(target);
    out.write(std::string_view("new partial"));
  }  // no commit: as if an exception unwound
  EXPECT_EQ(slurp(target), "old");
  int entries = 0;
  for (const auto& e : fs::directory_iterator(dir.path())) {
    (void)e;
    ++entries;
  }
  EXPECT_EQ(entries, 1);
}

TEST_F(AtomicFileWriterTest, MissingDirectoryIsAnIoErrorNamingThePath) {
  TempDir dir;
  FLUXVLA_EXPECT_THROW_WITH(AtomicFileWriter((dir.path() / "no" / "such" / "f").string()), IoError, "no/such",
                            "No such file");
}

}  // namespace
}  // namespace fluxvla::io
