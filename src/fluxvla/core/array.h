// Array: a dense, C-contiguous n-dimensional array of one DType — the carrier of the data
// contract (DESIGN.md section 5). No libtorch here; the model boundary wraps the bytes once
// with torch::from_blob.
//
// Ownership: an Array either owns its buffer (allocated here, 64-byte aligned, zero-filled) or
// borrows one (e.g. an mmap'd safetensors file) together with an optional keep-alive handle.
// Copying an Array is shallow: both copies view the same bytes, like torch::Tensor. copy() makes
// an owning deep copy. A read-only borrowed Array throws on mutable access.
// Shapes are int64 extents; a 0-d Array (shape []) holds one element.
// Thread-safety: concurrent reads are safe; writes need external synchronization.
#pragma once

#include <cstdint>
#include <cstring>
#include <initializer_list>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "fluxvla/core/dtype.h"
#include "fluxvla/core/error.h"

namespace fluxvla {

using Shape = std::vector<int64_t>;

// "[2, 3]"
std::string shape_to_string(const Shape& shape);
// Product of extents; throws InvalidArgument on negative extents or overflow.
int64_t shape_numel(const Shape& shape);

class Array {
 public:
  // An empty float32 array of shape [0].
  Array();

  // Owning, zero-filled.
  static Array zeros(DType dtype, Shape shape);
  // Owning, contents unspecified: for kernels that write every element (saves the zero fill,
  // which costs as much as the kernel for large images).
  static Array uninitialized(DType dtype, Shape shape);
  // Borrowing `data` (at least numel * dtype_size bytes). `keepalive` is held for the lifetime of
  // every Array viewing the bytes. The caller guarantees the buffer stays valid otherwise.
  static Array borrow(void* data, DType dtype, Shape shape, std::shared_ptr<const void> keepalive = nullptr);
  static Array borrow_readonly(const void* data, DType dtype, Shape shape,
                               std::shared_ptr<const void> keepalive = nullptr);

  // Owning copy of `values` with `shape` (numel must match).
  template <class T>
  static Array from_vector(const std::vector<T>& values, Shape shape) {
    Array out = zeros(dtype_of<T>, std::move(shape));
    if (static_cast<int64_t>(values.size()) != out.numel()) {
      throw InvalidArgument("Array::from_vector: " + std::to_string(values.size()) +
                            " values do not fill shape " + shape_to_string(out.shape()));
    }
    if (!values.empty()) std::memcpy(out.raw_mutable(), values.data(), values.size() * sizeof(T));
    return out;
  }
  // from_vector for std::vector<bool> (not contiguous in C++).
  static Array from_bools(const std::vector<bool>& values, Shape shape);
  // A 0-d array holding `value`.
  template <class T>
  static Array scalar(T value) {
    Array out = zeros(dtype_of<T>, {});
    std::memcpy(out.raw_mutable(), &value, sizeof(T));
    return out;
  }

  DType dtype() const { return dtype_; }
  const Shape& shape() const { return shape_; }
  size_t ndim() const { return shape_.size(); }
  // Extent of dimension `axis`; negative counts from the end. Throws on out-of-range axes.
  int64_t dim(int64_t axis) const;
  int64_t numel() const { return numel_; }
  size_t nbytes() const { return static_cast<size_t>(numel_) * dtype_size(dtype_); }
  bool is_readonly() const { return readonly_; }

  const void* raw() const { return data_; }
  // Throws InvalidArgument for read-only borrowed arrays.
  void* raw_mutable();

  // Typed views; throw InvalidArgument when T does not match dtype().
  template <class T>
  std::span<const T> span() const {
    check_dtype(dtype_of<T>, "span");
    return {static_cast<const T*>(data_), static_cast<size_t>(numel_)};
  }
  template <class T>
  std::span<T> mutable_span() {
    check_dtype(dtype_of<T>, "mutable_span");
    return {static_cast<T*>(raw_mutable()), static_cast<size_t>(numel_)};
  }

  // Bounds-checked element access by full index (one entry per dimension).
  template <class T>
  const T& at(std::initializer_list<int64_t> index) const {
    check_dtype(dtype_of<T>, "at");
    return static_cast<const T*>(data_)[offset_of(index)];
  }
  // Throws InvalidArgument for read-only borrowed arrays.
  template <class T>
  T& mutable_at(std::initializer_list<int64_t> index) {
    check_dtype(dtype_of<T>, "mutable_at");
    return static_cast<T*>(raw_mutable())[offset_of(index)];
  }

  // Element `i` (flat index) converted to double, for any dtype. Bounds-checked.
  double value_as_double(int64_t flat_index) const;

  // Same bytes, new shape (one extent may be -1). Throws when numel differs.
  Array reshape(Shape shape) const;
  // Rows [begin, end) along dimension 0, sharing the bytes. Throws on a bad range or 0-d arrays.
  Array slice(int64_t begin, int64_t end) const;
  // Owning deep copy.
  Array copy() const;
  // Owning copy converted to `dtype` (numeric conversion through double, so int64 beyond 2^53
  // loses precision; to bool means != 0).
  Array to(DType dtype) const;

  // "float32[16, 14]"
  std::string describe() const;

  // Same dtype, shape and bytes.
  bool equals(const Array& other) const;

 private:
  void check_dtype(DType wanted, const char* what) const;
  int64_t offset_of(std::initializer_list<int64_t> index) const;

  DType dtype_ = DType::kFloat32;
  Shape shape_;
  int64_t numel_ = 0;
  void* data_ = nullptr;
  bool readonly_ = false;
  std::shared_ptr<const void> holder_;  // owns the buffer or keeps the borrowed one alive
};

}  // namespace fluxvla
