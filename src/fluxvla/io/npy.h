// npy: NumPy's array file format (numpy.lib.format), versions 1.0, 2.0 and 3.0.
//
// Layout: "\x93NUMPY", major, minor, header length (u16 LE for 1.0, u32 LE for 2.0/3.0), an
// ASCII (3.0: UTF-8) Python dict literal {'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }
// padded with spaces and ending in '\n', then the raw C-order data.
//
// dtypes (descr): '|b1' bool, '|u1' uint8, '|i1' int8, '<i2' '<i4' '<i8', '<f2' '<f4' '<f8'.
// Big-endian descrs ('>i4', '>f8', ...) are read and byte-swapped; '=' means native (little).
// bfloat16 has no NumPy descr (ml_dtypes stores it as an opaque void type): writing a bfloat16
// Array throws InvalidArgument (convert with Array::to(DType::kFloat32), which is exact);
// reading a void descr ('|V2') throws FormatError.
// Rejected with FormatError naming the file: bad magic, unknown version, header past the end,
// a header that is not the expected dict literal, object ('|O') / pickled arrays, structured
// dtypes, unsupported descrs, fortran_order True, negative or overflowing shapes, data shorter
// or longer than the shape needs, bool bytes other than 0/1.
//
// Writing uses version 1.0 (2.0 when the header needs more than 65535 bytes) with the header
// padded so the data starts at a multiple of 64 bytes, like numpy; files are written atomically.
// Thread-safety: free functions, no shared state.
#pragma once

#include <cstdint>
#include <filesystem>
#include <span>
#include <string>

#include "fluxvla/core/array.h"

namespace fluxvla::io {

struct NpyHeader {
  int major_version = 1;
  int minor_version = 0;
  std::string descr;  // as written, e.g. "<f4"
  DType dtype = DType::kFloat32;
  bool big_endian = false;
  bool fortran_order = false;
  Shape shape;
  size_t data_offset = 0;  // bytes before the data
};

// Parses the header at the start of `bytes`. `what` names the file in errors.
// Throws FormatError (see above; fortran_order True is reported by decode, not here).
NpyHeader parse_npy_header(std::span<const uint8_t> bytes, const std::string& what);

// Decodes a whole .npy buffer into an owning Array (native byte order).
Array decode_npy(std::span<const uint8_t> bytes, const std::string& what = "<npy buffer>");
// Reads `path` (IoError when it cannot be read).
Array read_npy(const std::filesystem::path& path);

// The .npy bytes of `array`. Throws InvalidArgument for bfloat16.
std::string encode_npy(const Array& array);
// Writes `array` to `path` atomically.
void write_npy(const std::filesystem::path& path, const Array& array);

// "<f4" for float32 and so on; throws InvalidArgument for bfloat16.
std::string npy_descr(DType dtype);

}  // namespace fluxvla::io
