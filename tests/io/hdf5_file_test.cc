#include "fluxvla/io/hdf5_file.h"

#include "fluxvla/core/error.h"
#include "test_support.h"

namespace fluxvla::io {
namespace {

class Hdf5FileTest : public testing::FluxvlaTest {
 protected:
  testing::TempDir dir_;
};

// Writing HDF5 needs h5py (tests/interop/test_aloha_hdf5.py covers reading real files); here the
// error paths that need no fixture file.
TEST_F(Hdf5FileTest, MissingAndNonHdf5FilesAreNamedErrors) {
  FLUXVLA_EXPECT_THROW_WITH(Hdf5File(dir_.path() / "missing.hdf5"), IoError, "missing.hdf5", "no such file");
  const auto text = dir_.write("episode_0.hdf5", "not an hdf5 file at all");
  FLUXVLA_EXPECT_THROW_WITH(Hdf5File{text}, FormatError, "episode_0.hdf5", "not a readable HDF5 file");
}

}  // namespace
}  // namespace fluxvla::io
