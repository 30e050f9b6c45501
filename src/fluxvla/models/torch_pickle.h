// Python torch.save checkpoints (the zip format, torch >= 1.6) read without Python and without
// libtorch's pickle_load: a restricted unpickler for exactly what torch.save of (nested) dicts /
// OrderedDicts of tensors produces. Nothing in the file is ever executed or imported.
//
//   StateDict state = read_torch_pickle("pytorch_model.bin");   // throws FormatError on anything else
//
// File layout (a zip archive, records normally stored uncompressed, all under one top folder whose
// name varies: "archive/", "<file stem>/"); records are read with caffe2::serialize::PyTorchStreamReader:
//   <archive>/data.pkl     the pickled object (pickle protocol 2 by default; 2-5 accepted)
//   <archive>/data/<key>   one storage's raw bytes: numel * element size, little-endian
//   <archive>/version      format version (checked by PyTorchStreamReader)
//   <archive>/byteorder    "little" or "big" (written by newer torch; absent = little). Only
//                          "little" is read; "big" is a FormatError.
// A tensor in data.pkl is torch._utils._rebuild_tensor_v2(storage, storage_offset, size, stride,
// requires_grad, backward_hooks[, metadata]) whose storage is a persistent id (BINPERSID) tuple
// ('storage', torch.<T>Storage, key, location, numel); nn.Parameter wraps it in
// torch._utils._rebuild_parameter(tensor, requires_grad, backward_hooks).
//
// Accepted opcodes: PROTO, FRAME, STOP, MARK, POP, POP_MARK, DUP, NONE, NEWTRUE, NEWFALSE,
// BININT, BININT1, BININT2, LONG1, BINFLOAT, BINUNICODE, SHORT_BINUNICODE, BINUNICODE8,
// SHORT_BINBYTES, BINBYTES, BINBYTES8, EMPTY_TUPLE, TUPLE, TUPLE1-3, EMPTY_LIST, LIST, APPEND,
// APPENDS, EMPTY_DICT, DICT, SETITEM, SETITEMS, BINPUT, LONG_BINPUT, MEMOIZE, BINGET, LONG_BINGET,
// GLOBAL, STACK_GLOBAL, REDUCE, BUILD (only on a dict: OrderedDict's `_metadata` attribute, ignored),
// BINPERSID (only ('storage', ...) tuples). Anything else is a FormatError.
// Accepted globals (the allow-list; each is a known constructor interpreted here, never called):
//   collections.OrderedDict                       () or ([(key, value), ...]) -> a dict
//   torch._utils._rebuild_tensor_v2               -> a tensor (metadata, when present, must be empty)
//   torch._utils._rebuild_parameter(_with_state)  -> its tensor (requires_grad / state dropped)
//   torch.{Float,Double,Half,BFloat16,Long,Int,Short,Char,Byte,Bool}Storage (also torch.cuda.*,
//     which older torch wrote for CUDA tensors; always loaded on CPU, whatever the location)
//   torch.jit._pickle.restore_type_tag / build_{int,double,bool,tensor}list (torch::pickle_save)
//   torch.Size(tuple) -> the tuple; torch dtypes (torch.float32, ...) and _codecs.encode (bytes in
//     protocol 2): opaque values, never tensors.
// Any other global (e.g. os.system, numpy scalars, argparse.Namespace: arbitrary code in Python)
// is a FormatError naming it. Every error found in the pickle names the file, "data.pkl", the
// opcode or global and its byte offset in data.pkl.
//
// Result: the tensors in pickle order, nested dicts flattened with '.' ("model.fc.weight"); int
// dict keys become decimal names ("state.0.exp_avg"); list / tuple elements are flattened by
// index ("0.weight"). Non-tensor leaves (ints, floats, strings, None, dtypes: e.g. "epoch": 3
// next to the state dict) are ignored without error or report; a dict key that is neither str
// nor int is an error only when its value holds tensors. Two tensors flattened to one name, and a
// bare tensor (torch.save(tensor): no name), are errors.
// Tensors: dtype from the storage class, as_strided(size, stride, storage_offset) over the storage
// bytes (non-contiguous views kept exact), then copied into a contiguous tensor that owns its
// memory (a tensor that alone covers its whole storage, contiguously, keeps the record's buffer
// instead: no copy). Tensors that shared one storage in Python (tied weights, views) become
// independent copies. The view must lie inside its storage; the storage record must hold exactly numel *
// element size bytes; a missing record is a FormatError naming it and the tensor.
// Not supported (FormatError): the legacy non-zip format (torch < 1.6 or
// _use_new_zipfile_serialization=False), big-endian files, complex / quantized / sparse tensors,
// tensor subclasses, pickles of arbitrary Python objects.
#pragma once

#include <filesystem>

#include "fluxvla/models/weights.h"

namespace fluxvla::models {

enum class TorchFileKind {
  kNotZip,       // neither a zip nor a legacy torch.save file
  kLegacy,       // legacy torch.save (non-zip; starts with the pickled magic number): not readable
  kPickle,       // zip with data.pkl and no constants.pkl: Python torch.save, C++ torch::pickle_save
  kTorchScript,  // zip with constants.pkl: C++ torch::save / torch.jit.save (torch::serialize archive)
  kOtherZip,     // zip without data.pkl
};

// Looks at the first bytes and, for a zip, its record names. Throws IoError when the file cannot
// be opened, FormatError naming the file when it starts like a zip but cannot be read as one
// (truncated, corrupt).
TorchFileKind classify_torch_file(const std::filesystem::path& path);

// Reads a kPickle file as described above. Throws IoError / FormatError naming the file.
StateDict read_torch_pickle(const std::filesystem::path& path);

}  // namespace fluxvla::models
