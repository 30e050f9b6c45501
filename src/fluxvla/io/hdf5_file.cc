#include "fluxvla/io/hdf5_file.h"

#include <fmt/format.h>
#include <hdf5.h>

#include <algorithm>

#include "fluxvla/core/error.h"

namespace fluxvla::io {
namespace {

// Closes an HDF5 handle with the matching function when it leaves scope.
class Handle {
 public:
  Handle(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
  ~Handle() {
    if (id_ >= 0) close_(id_);
  }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  hid_t get() const { return id_; }
  bool ok() const { return id_ >= 0; }

 private:
  hid_t id_;
  herr_t (*close_)(hid_t);
};

void silence_hdf5() {
  static const bool done = [] {
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    return true;
  }();
  (void)done;
}

struct MemoryType {
  DType dtype;
  hid_t native;
};

MemoryType memory_type(hid_t type, const std::string& what) {
  const H5T_class_t cls = H5Tget_class(type);
  const size_t size = H5Tget_size(type);
  if (cls == H5T_FLOAT) {
    if (size == 4) return {DType::kFloat32, H5T_NATIVE_FLOAT};
    if (size == 8) return {DType::kFloat64, H5T_NATIVE_DOUBLE};
    throw FormatError(fmt::format("{}: {}-byte floats are not supported", what, size));
  }
  if (cls == H5T_INTEGER) {
    const bool is_signed = H5Tget_sign(type) == H5T_SGN_2;
    switch (size) {
      case 1:
        return is_signed ? MemoryType{DType::kInt8, H5T_NATIVE_INT8}
                         : MemoryType{DType::kUInt8, H5T_NATIVE_UINT8};
      case 2:
        return is_signed ? MemoryType{DType::kInt16, H5T_NATIVE_INT16}
                         : MemoryType{DType::kInt32, H5T_NATIVE_INT32};
      case 4:
        return is_signed ? MemoryType{DType::kInt32, H5T_NATIVE_INT32}
                         : MemoryType{DType::kInt64, H5T_NATIVE_INT64};
      case 8: return {DType::kInt64, H5T_NATIVE_INT64};
      default: break;
    }
  }
  if (cls == H5T_ENUM && size == 1) return {DType::kBool, H5T_NATIVE_UINT8};  // h5py bools
  throw FormatError(
      fmt::format("{}: HDF5 type class {} ({} bytes) is not numeric", what, static_cast<int>(cls), size));
}

}  // namespace

Hdf5File::Hdf5File(const std::filesystem::path& path) : path_(path.string()) {
  silence_hdf5();
  if (!std::filesystem::exists(path)) throw IoError(fmt::format("{}: no such file", path_));
  file_ = H5Fopen(path_.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  if (file_ < 0) throw FormatError(fmt::format("{}: not a readable HDF5 file", path_));
}

Hdf5File::~Hdf5File() {
  if (file_ >= 0) H5Fclose(file_);
}

bool Hdf5File::exists(const std::string& name) const {
  if (name == "/") return true;
  // H5Lexists needs every intermediate link to exist: walk the path.
  std::string prefix;
  size_t start = name.front() == '/' ? 1 : 0;
  while (start <= name.size()) {
    const size_t slash = name.find('/', start);
    prefix = name.substr(0, slash == std::string::npos ? name.size() : slash);
    if (H5Lexists(file_, prefix.c_str(), H5P_DEFAULT) <= 0) return false;
    if (slash == std::string::npos) break;
    start = slash + 1;
  }
  return true;
}

std::vector<std::string> Hdf5File::list(const std::string& name) const {
  Handle group(H5Gopen2(file_, name.c_str(), H5P_DEFAULT), H5Gclose);
  if (!group.ok()) throw FormatError(fmt::format("{}: no group '{}'", path_, name));
  H5G_info_t info;
  if (H5Gget_info(group.get(), &info) < 0)
    throw FormatError(fmt::format("{}: cannot list group '{}'", path_, name));
  std::vector<std::string> out;
  for (hsize_t i = 0; i < info.nlinks; ++i) {
    const ssize_t n =
        H5Lget_name_by_idx(group.get(), ".", H5_INDEX_NAME, H5_ITER_INC, i, nullptr, 0, H5P_DEFAULT);
    if (n < 0) continue;
    std::string member(static_cast<size_t>(n), '\0');
    H5Lget_name_by_idx(group.get(), ".", H5_INDEX_NAME, H5_ITER_INC, i, member.data(), member.size() + 1,
                       H5P_DEFAULT);
    out.push_back(member);
  }
  std::sort(out.begin(), out.end());
  return out;
}

Shape Hdf5File::shape(const std::string& name) const {
  Handle dataset(H5Dopen2(file_, name.c_str(), H5P_DEFAULT), H5Dclose);
  if (!dataset.ok()) throw FormatError(fmt::format("{}: no dataset '{}'", path_, name));
  Handle space(H5Dget_space(dataset.get()), H5Sclose);
  const int rank = H5Sget_simple_extent_ndims(space.get());
  if (rank < 0) throw FormatError(fmt::format("{}: dataset '{}' has no simple shape", path_, name));
  std::vector<hsize_t> dims(rank);
  H5Sget_simple_extent_dims(space.get(), dims.data(), nullptr);
  return Shape(dims.begin(), dims.end());
}

Array Hdf5File::read(const std::string& name) const {
  const Shape s = shape(name);
  return read_rows(name, 0, s.empty() ? 1 : s[0]);
}

Array Hdf5File::read_rows(const std::string& name, int64_t begin, int64_t end) const {
  const std::string what = fmt::format("{}: dataset '{}'", path_, name);
  Handle dataset(H5Dopen2(file_, name.c_str(), H5P_DEFAULT), H5Dclose);
  if (!dataset.ok()) throw FormatError(fmt::format("{}: no dataset '{}'", path_, name));
  Handle type(H5Dget_type(dataset.get()), H5Tclose);
  const MemoryType mem = memory_type(type.get(), what);
  Shape full = shape(name);
  if (full.empty()) {
    Array out = Array::zeros(mem.dtype, {});
    if (H5Dread(dataset.get(), mem.native, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.raw_mutable()) < 0) {
      throw FormatError(what + ": read failed");
    }
    return out;
  }
  if (begin < 0 || end < begin || end > full[0]) {
    throw InvalidArgument(fmt::format("{}: rows [{}, {}) outside [0, {})", what, begin, end, full[0]));
  }
  Shape out_shape = full;
  out_shape[0] = end - begin;
  Array out = Array::zeros(mem.dtype, out_shape);
  if (out.numel() == 0) return out;
  Handle file_space(H5Dget_space(dataset.get()), H5Sclose);
  std::vector<hsize_t> start(full.size(), 0), count(full.begin(), full.end());
  start[0] = static_cast<hsize_t>(begin);
  count[0] = static_cast<hsize_t>(end - begin);
  H5Sselect_hyperslab(file_space.get(), H5S_SELECT_SET, start.data(), nullptr, count.data(), nullptr);
  Handle mem_space(H5Screate_simple(static_cast<int>(count.size()), count.data(), nullptr), H5Sclose);
  if (H5Dread(dataset.get(), mem.native, mem_space.get(), file_space.get(), H5P_DEFAULT, out.raw_mutable()) <
      0) {
    throw FormatError(what + ": read failed (corrupt or truncated file?)");
  }
  return out;
}

std::optional<double> Hdf5File::attribute(const std::string& object, const std::string& attribute) const {
  if (H5Aexists_by_name(file_, object.c_str(), attribute.c_str(), H5P_DEFAULT) <= 0) return std::nullopt;
  Handle attr(H5Aopen_by_name(file_, object.c_str(), attribute.c_str(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  if (!attr.ok()) return std::nullopt;
  double value = 0;
  if (H5Aread(attr.get(), H5T_NATIVE_DOUBLE, &value) < 0) {
    throw FormatError(fmt::format("{}: attribute '{}' of '{}' is not a number", path_, attribute, object));
  }
  return value;
}

}  // namespace fluxvla::io
