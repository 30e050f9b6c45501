#include "fluxvla/core/array.h"

#include <fmt/format.h>

#include <cstdlib>
#include <limits>

namespace fluxvla {
namespace {

constexpr size_t kAlignment = 64;

struct AlignedFree {
  void operator()(const void* p) const { std::free(const_cast<void*>(p)); }
};

template <class T>
double load_as_double(const void* data, int64_t i) {
  const T v = static_cast<const T*>(data)[i];
  if constexpr (std::is_same_v<T, Float16> || std::is_same_v<T, BFloat16>) {
    return static_cast<double>(v.to_float());
  } else {
    return static_cast<double>(v);
  }
}

template <class T>
void store_from_double(void* data, int64_t i, double v) {
  T* out = static_cast<T*>(data) + i;
  if constexpr (std::is_same_v<T, Float16> || std::is_same_v<T, BFloat16>) {
    *out = T::from_float(static_cast<float>(v));
  } else if constexpr (std::is_same_v<T, bool>) {
    *out = v != 0.0;
  } else {
    *out = static_cast<T>(v);
  }
}

template <class Fn>
void dispatch(DType dtype, Fn&& fn) {
  switch (dtype) {
    case DType::kBool: return fn(bool{});
    case DType::kUInt8: return fn(uint8_t{});
    case DType::kInt8: return fn(int8_t{});
    case DType::kInt16: return fn(int16_t{});
    case DType::kInt32: return fn(int32_t{});
    case DType::kInt64: return fn(int64_t{});
    case DType::kFloat16: return fn(Float16{});
    case DType::kBFloat16: return fn(BFloat16{});
    case DType::kFloat32: return fn(float{});
    case DType::kFloat64: return fn(double{});
  }
}

}  // namespace

std::string shape_to_string(const Shape& shape) {
  std::string out = "[";
  for (size_t i = 0; i < shape.size(); ++i) out += (i ? ", " : "") + std::to_string(shape[i]);
  return out + "]";
}

int64_t shape_numel(const Shape& shape) {
  int64_t n = 1;
  for (const int64_t extent : shape) {
    if (extent < 0) throw InvalidArgument("negative extent in shape " + shape_to_string(shape));
    if (extent != 0 && n > std::numeric_limits<int64_t>::max() / extent) {
      throw InvalidArgument("shape " + shape_to_string(shape) + " has too many elements");
    }
    n *= extent;
  }
  return n;
}

Array::Array() : shape_{0} {}

Array Array::uninitialized(DType dtype, Shape shape) {
  Array out;
  out.dtype_ = dtype;
  out.numel_ = shape_numel(shape);
  out.shape_ = std::move(shape);
  const size_t bytes = out.nbytes();
  const size_t rounded = ((bytes + kAlignment - 1) / kAlignment) * kAlignment;
  void* p = std::aligned_alloc(kAlignment, rounded == 0 ? kAlignment : rounded);
  if (p == nullptr) throw Error(fmt::format("out of memory allocating {} bytes for an array", bytes));
  out.holder_ = std::shared_ptr<const void>(p, AlignedFree());
  out.data_ = p;
  return out;
}

Array Array::zeros(DType dtype, Shape shape) {
  Array out = uninitialized(dtype, std::move(shape));
  const size_t bytes = out.nbytes();
  std::memset(out.data_, 0, bytes == 0 ? 1 : bytes);
  return out;
}

Array Array::borrow(void* data, DType dtype, Shape shape, std::shared_ptr<const void> keepalive) {
  Array out;
  out.dtype_ = dtype;
  out.numel_ = shape_numel(shape);
  out.shape_ = std::move(shape);
  if (data == nullptr && out.numel_ > 0) throw InvalidArgument("Array::borrow: null data");
  out.data_ = data;
  out.holder_ = std::move(keepalive);
  return out;
}

Array Array::borrow_readonly(const void* data, DType dtype, Shape shape,
                             std::shared_ptr<const void> keepalive) {
  Array out = borrow(const_cast<void*>(data), dtype, std::move(shape), std::move(keepalive));
  out.readonly_ = true;
  return out;
}

Array Array::from_bools(const std::vector<bool>& values, Shape shape) {
  Array out = zeros(DType::kBool, std::move(shape));
  if (static_cast<int64_t>(values.size()) != out.numel()) {
    throw InvalidArgument(fmt::format("Array::from_bools: {} values do not fill shape {}", values.size(),
                                      shape_to_string(out.shape())));
  }
  bool* p = static_cast<bool*>(out.raw_mutable());
  for (size_t i = 0; i < values.size(); ++i) p[i] = values[i];
  return out;
}

int64_t Array::dim(int64_t axis) const {
  const int64_t n = static_cast<int64_t>(shape_.size());
  const int64_t a = axis < 0 ? axis + n : axis;
  if (a < 0 || a >= n) {
    throw InvalidArgument(fmt::format("axis {} out of range for {}", axis, describe()));
  }
  return shape_[a];
}

void* Array::raw_mutable() {
  if (readonly_) throw InvalidArgument("cannot write to read-only array " + describe());
  return data_;
}

void Array::check_dtype(DType wanted, const char* what) const {
  if (wanted != dtype_) {
    throw InvalidArgument(fmt::format("Array::{}<{}> on a {} array", what, dtype_name(wanted), describe()));
  }
}

int64_t Array::offset_of(std::initializer_list<int64_t> index) const {
  if (index.size() != shape_.size()) {
    throw InvalidArgument(
        fmt::format("index with {} entries into {} array {}", index.size(), shape_.size(), describe()));
  }
  int64_t offset = 0;
  size_t axis = 0;
  for (const int64_t i : index) {
    if (i < 0 || i >= shape_[axis]) {
      throw InvalidArgument(fmt::format("index {} out of range for axis {} of {}", i, axis, describe()));
    }
    offset = offset * shape_[axis] + i;
    ++axis;
  }
  return offset;
}

double Array::value_as_double(int64_t flat_index) const {
  if (flat_index < 0 || flat_index >= numel_) {
    throw InvalidArgument(fmt::format("flat index {} out of range for {}", flat_index, describe()));
  }
  double out = 0;
  dispatch(dtype_, [&](auto tag) { out = load_as_double<decltype(tag)>(data_, flat_index); });
  return out;
}

Array Array::reshape(Shape shape) const {
  int64_t known = 1;
  int infer = -1;
  for (size_t i = 0; i < shape.size(); ++i) {
    if (shape[i] == -1) {
      if (infer >= 0) throw InvalidArgument("reshape: more than one -1 in " + shape_to_string(shape));
      infer = static_cast<int>(i);
    } else if (shape[i] < 0) {
      throw InvalidArgument("reshape: negative extent in " + shape_to_string(shape));
    } else {
      known *= shape[i];
    }
  }
  if (infer >= 0) {
    if (known == 0 || numel_ % known != 0) {
      throw InvalidArgument(fmt::format("reshape: cannot view {} as {}", describe(), shape_to_string(shape)));
    }
    shape[infer] = numel_ / known;
  }
  if (shape_numel(shape) != numel_) {
    throw InvalidArgument(fmt::format("reshape: cannot view {} as {}", describe(), shape_to_string(shape)));
  }
  Array out = *this;
  out.shape_ = std::move(shape);
  return out;
}

Array Array::slice(int64_t begin, int64_t end) const {
  if (shape_.empty()) throw InvalidArgument("slice of a 0-d array " + describe());
  if (begin < 0 || end < begin || end > shape_[0]) {
    throw InvalidArgument(fmt::format("slice [{}, {}) out of range for {}", begin, end, describe()));
  }
  const int64_t row = shape_[0] == 0 ? 0 : numel_ / shape_[0];
  Array out = *this;
  out.shape_[0] = end - begin;
  out.numel_ = row * (end - begin);
  out.data_ = static_cast<char*>(data_) + static_cast<size_t>(begin * row) * dtype_size(dtype_);
  return out;
}

Array Array::copy() const {
  Array out = zeros(dtype_, shape_);
  if (nbytes() > 0) std::memcpy(out.data_, data_, nbytes());
  return out;
}

Array Array::to(DType dtype) const {
  if (dtype == dtype_) return copy();
  Array out = zeros(dtype, shape_);
  dispatch(dtype_, [&](auto src_tag) {
    using Src = decltype(src_tag);
    dispatch(dtype, [&](auto dst_tag) {
      using Dst = decltype(dst_tag);
      for (int64_t i = 0; i < numel_; ++i)
        store_from_double<Dst>(out.data_, i, load_as_double<Src>(data_, i));
    });
  });
  return out;
}

std::string Array::describe() const { return std::string(dtype_name(dtype_)) + shape_to_string(shape_); }

bool Array::equals(const Array& other) const {
  return dtype_ == other.dtype_ && shape_ == other.shape_ &&
         (nbytes() == 0 || std::memcmp(data_, other.data_, nbytes()) == 0);
}

}  // namespace fluxvla
