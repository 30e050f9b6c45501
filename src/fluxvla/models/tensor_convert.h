// The model boundary: fluxvla::Array <-> torch::Tensor (DESIGN.md section 3).
//
// tensor_from_array wraps the Array's bytes without copying (torch::from_blob); the tensor holds
// a copy of the Array (a shared handle), so the bytes stay valid as long as the tensor lives.
// A read-only Array (e.g. a mapped safetensors file) gives a tensor that must not be written:
// libtorch 1.13 has no read-only tensors, so writing it is undefined (the mapping is PROT_READ
// and the process faults). Clone before writing.
// array_from_tensor copies (contiguous, CPU) into an owning Array.
// dtypes: bool, uint8, int8, int16, int32, int64, float16, bfloat16, float32, float64 both ways;
// other torch dtypes throw InvalidArgument.
// Thread-safety: free functions, no shared state.
#pragma once

#include <torch/torch.h>

#include "fluxvla/core/array.h"

namespace fluxvla::models {

torch::Dtype to_torch_dtype(DType dtype);
DType from_torch_dtype(torch::Dtype dtype);

torch::Tensor tensor_from_array(const Array& array);
Array array_from_tensor(const torch::Tensor& tensor);

}  // namespace fluxvla::models
