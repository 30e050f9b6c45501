// Hdf5File: read-only access to HDF5 files (libhdf5 1.10 C API) for dataset converters:
// group listing, dataset shapes, whole numeric datasets as Arrays, scalar attributes.
//
// Numeric datasets are read into the nearest Array dtype (bool / uint8 / int8 / int16 / int32 /
// int64 / float32 / float64; unsigned 16/32-bit widen to int32 / int64). HDF5's own error printing
// is silenced; failures throw IoError (open) or FormatError naming the file and the object path.
// Thread-safety: Debian's serial libhdf5 is not thread-safe; use from one thread.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "fluxvla/core/array.h"

namespace fluxvla::io {

class Hdf5File {
 public:
  explicit Hdf5File(const std::filesystem::path& path);
  ~Hdf5File();
  Hdf5File(const Hdf5File&) = delete;
  Hdf5File& operator=(const Hdf5File&) = delete;

  const std::string& path() const { return path_; }
  // Whether an object (group or dataset) exists at `name` ("/observations/qpos").
  bool exists(const std::string& name) const;
  // Member names of the group at `name`, sorted.
  std::vector<std::string> list(const std::string& name) const;
  // Shape of the dataset at `name`.
  Shape shape(const std::string& name) const;
  // The whole dataset. Throws FormatError for non-numeric types.
  Array read(const std::string& name) const;
  // Rows [begin, end) of the first dimension.
  Array read_rows(const std::string& name, int64_t begin, int64_t end) const;
  // A scalar numeric or boolean attribute of the object at `object` (root: "/"), as double.
  std::optional<double> attribute(const std::string& object, const std::string& attribute) const;

 private:
  std::string path_;
  int64_t file_ = -1;  // hid_t
};

}  // namespace fluxvla::io
