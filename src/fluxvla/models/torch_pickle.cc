// Restricted reader for Python torch.save zip checkpoints (torch_pickle.h).
// Opcode meanings and argument encodings: CPython's Lib/pickletools.py (the opcode table);
// the torch.save layout: torch/serialization.py (_save, _load) and torch/_tensor.py
// (_reduce_ex_internal) of torch 1.13.
#include "fluxvla/models/torch_pickle.h"

#include <caffe2/serialize/inline_container.h>

#include <bit>
#include <cctype>
#include <cstdint>
#include <cstring>
#include <deque>
#include <fstream>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <utility>
#include <vector>

#include "fluxvla/core/check.h"
#include "fluxvla/core/error.h"

namespace fluxvla::models {
namespace {

static_assert(std::endian::native == std::endian::little,
              "torch.save storages are little-endian; this reader copies them as is");

namespace fs = std::filesystem;

// Deeper nesting (or a cycle built through the memo) is refused when flattening.
constexpr int kMaxDepth = 128;

std::string first_line(const std::string& s) { return s.substr(0, s.find('\n')); }

std::unique_ptr<caffe2::serialize::PyTorchStreamReader> open_zip(const fs::path& path) {
  try {
    return std::make_unique<caffe2::serialize::PyTorchStreamReader>(path.string());
  } catch (const c10::Error& e) {
    throw FormatError(
        fmt::format("{}: starts like a zip archive but cannot be read as one (truncated or "
                    "corrupt?): {}",
                    path.string(), first_line(e.what_without_backtrace())));
  }
}

// ---------------------------------------------------------------------------------------------
// Values

enum class Callable {
  kNone,  // not callable (storage class, dtype)
  kOrderedDict,
  kRebuildTensorV2,
  kRebuildParameter,           // (tensor, requires_grad, hooks)
  kRebuildParameterWithState,  // (tensor, requires_grad, hooks, state)
  kRestoreTypeTag,             // (obj, type string) -> obj
  kBuildList,                  // (list,) -> list
  kTorchSize,                  // (tuple,) -> tuple
  kCodecsEncode,               // (str, encoding) -> bytes
};

struct Storage {
  std::string key;
  torch::ScalarType dtype = torch::kFloat32;
  int64_t numel = 0;
};

struct Value {
  enum class Kind {
    kNone,
    kBool,
    kInt,
    kBigInt,
    kFloat,
    kString,
    kBytes,
    kTuple,
    kList,
    kDict,
    kGlobal,
    kStorage,
    kTensor
  };
  Kind kind = Kind::kNone;
  int64_t i = 0;                                   // kBool, kInt
  double f = 0;                                    // kFloat
  std::string s;                                   // kString, kBytes, kGlobal (module.name)
  std::vector<Value*> items;                       // kTuple, kList
  std::vector<std::pair<Value*, Value*>> entries;  // kDict, insertion order
  std::unordered_map<std::string, size_t> index;   // kDict: str / int key -> entries position
  Callable callable = Callable::kNone;             // kGlobal
  std::optional<torch::ScalarType> storage_dtype;  // kGlobal: a storage class
  const Storage* storage = nullptr;                // kStorage, kTensor
  int64_t offset = 0;                              // kTensor
  std::vector<int64_t> sizes, strides;             // kTensor
};

const char* kind_name(Value::Kind kind) {
  switch (kind) {
    case Value::Kind::kNone: return "None";
    case Value::Kind::kBool: return "bool";
    case Value::Kind::kInt: return "int";
    case Value::Kind::kBigInt: return "int (more than 64 bits)";
    case Value::Kind::kFloat: return "float";
    case Value::Kind::kString: return "str";
    case Value::Kind::kBytes: return "bytes";
    case Value::Kind::kTuple: return "tuple";
    case Value::Kind::kList: return "list";
    case Value::Kind::kDict: return "dict";
    case Value::Kind::kGlobal: return "global";
    case Value::Kind::kStorage: return "storage";
    case Value::Kind::kTensor: return "tensor";
  }
  return "?";
}

// The names of the standard opcodes we refuse, for messages.
const char* refused_opcode_name(uint8_t op) {
  switch (op) {
    case 'I': return "INT";
    case 'L': return "LONG";
    case 'F': return "FLOAT";
    case 'S': return "STRING";
    case 'T': return "BINSTRING";
    case 'U': return "SHORT_BINSTRING";
    case 'V': return "UNICODE";
    case 'P': return "PERSID";
    case 'p': return "PUT";
    case 'g': return "GET";
    case 'i': return "INST";
    case 'o': return "OBJ";
    case 0x81: return "NEWOBJ";
    case 0x92: return "NEWOBJ_EX";
    case 0x82: return "EXT1";
    case 0x83: return "EXT2";
    case 0x84: return "EXT4";
    case 0x8b: return "LONG4";
    case 0x8f: return "EMPTY_SET";
    case 0x90: return "ADDITEMS";
    case 0x91: return "FROZENSET";
    case 0x96: return "BYTEARRAY8";
    case 0x97: return "NEXT_BUFFER";
    case 0x98: return "READONLY_BUFFER";
    default: return nullptr;
  }
}

struct GlobalInfo {
  Callable callable = Callable::kNone;
  std::optional<torch::ScalarType> storage_dtype;
};

std::optional<GlobalInfo> allowed_global(const std::string& module, const std::string& name) {
  static const std::map<std::string, torch::ScalarType> storages = {
      {"FloatStorage", torch::kFloat32}, {"DoubleStorage", torch::kFloat64},
      {"HalfStorage", torch::kFloat16},  {"BFloat16Storage", torch::kBFloat16},
      {"LongStorage", torch::kInt64},    {"IntStorage", torch::kInt32},
      {"ShortStorage", torch::kInt16},   {"CharStorage", torch::kInt8},
      {"ByteStorage", torch::kUInt8},    {"BoolStorage", torch::kBool}};
  static const std::unordered_set<std::string> dtypes = {
      "float32", "float", "float64", "double", "float16", "half", "bfloat16", "int64",
      "long",    "int32", "int",     "int16",  "short",   "int8", "uint8",    "bool"};
  if (module == "collections" && name == "OrderedDict") return GlobalInfo{Callable::kOrderedDict, {}};
  if (module == "torch._utils") {
    if (name == "_rebuild_tensor_v2") return GlobalInfo{Callable::kRebuildTensorV2, {}};
    if (name == "_rebuild_parameter") return GlobalInfo{Callable::kRebuildParameter, {}};
    if (name == "_rebuild_parameter_with_state") return GlobalInfo{Callable::kRebuildParameterWithState, {}};
  }
  if (module == "torch.jit._pickle") {
    if (name == "restore_type_tag") return GlobalInfo{Callable::kRestoreTypeTag, {}};
    if (name == "build_intlist" || name == "build_doublelist" || name == "build_boollist" ||
        name == "build_tensorlist") {
      return GlobalInfo{Callable::kBuildList, {}};
    }
  }
  if (module == "torch" || module == "torch.cuda") {
    if (const auto it = storages.find(name); it != storages.end())
      return GlobalInfo{Callable::kNone, it->second};
  }
  if (module == "torch" && name == "Size") return GlobalInfo{Callable::kTorchSize, {}};
  if (module == "torch" && dtypes.count(name)) return GlobalInfo{};
  if (module == "_codecs" && name == "encode") return GlobalInfo{Callable::kCodecsEncode, {}};
  return std::nullopt;
}

// ---------------------------------------------------------------------------------------------
// Unpickler

class Unpickler {
 public:
  Unpickler(const uint8_t* data, size_t size, std::string what)
      : data_(data), size_(size), what_(std::move(what)) {}

  Value* load() {
    while (true) {
      if (pos_ >= size_) fail(pos_, "truncated: the pickle ends without STOP");
      op_pos_ = pos_;
      const uint8_t op = data_[pos_++];
      if (op == '.') {  // STOP
        if (stack_.empty()) fail(op_pos_, "STOP with an empty stack");
        return stack_.back();
      }
      step(op);
    }
  }

  const std::string& what() const { return what_; }

 private:
  [[noreturn]] void fail(size_t at, const std::string& message) const {
    throw FormatError(fmt::format("{}: {} at byte {}", what_, message, at));
  }

  // Reading arguments.
  const uint8_t* take(uint64_t n) {
    if (n > size_ - pos_)
      fail(op_pos_, fmt::format("truncated: an argument of {} bytes runs past the end", n));
    const uint8_t* p = data_ + pos_;
    pos_ += n;
    return p;
  }
  uint64_t le(int bytes) {
    const uint8_t* p = take(static_cast<uint64_t>(bytes));
    uint64_t v = 0;
    for (int k = bytes - 1; k >= 0; --k) v = (v << 8) | p[k];
    return v;
  }
  std::string line() {
    const size_t start = pos_;
    while (pos_ < size_ && data_[pos_] != '\n') {
      if (pos_ - start > 1024) fail(op_pos_, "GLOBAL name longer than 1024 bytes");
      ++pos_;
    }
    if (pos_ >= size_) fail(op_pos_, "truncated: GLOBAL without its newline");
    std::string out(reinterpret_cast<const char*>(data_ + start), pos_ - start);
    ++pos_;
    return out;
  }

  // Values and the stack.
  Value* make(Value::Kind kind) {
    values_.emplace_back();
    values_.back().kind = kind;
    return &values_.back();
  }
  Value* make_int(int64_t v) {
    Value* out = make(Value::Kind::kInt);
    out->i = v;
    return out;
  }
  Value* make_string(Value::Kind kind, uint64_t n) {
    const uint8_t* p = take(n);
    Value* out = make(kind);
    out->s.assign(reinterpret_cast<const char*>(p), n);
    return out;
  }
  void push(Value* v) { stack_.push_back(v); }
  Value* pop() {
    if (stack_.size() <= mark_floor()) fail(op_pos_, "stack underflow");
    Value* v = stack_.back();
    stack_.pop_back();
    return v;
  }
  Value* top() {
    if (stack_.size() <= mark_floor()) fail(op_pos_, "stack underflow");
    return stack_.back();
  }
  size_t mark_floor() const { return marks_.empty() ? 0 : marks_.back(); }
  std::vector<Value*> pop_mark() {
    if (marks_.empty()) fail(op_pos_, "no MARK on the stack");
    const size_t at = marks_.back();
    marks_.pop_back();
    std::vector<Value*> items(stack_.begin() + static_cast<std::ptrdiff_t>(at), stack_.end());
    stack_.resize(at);
    return items;
  }
  Value* expect(Value* v, Value::Kind kind, const char* role) {
    if (v->kind != kind)
      fail(op_pos_, fmt::format("{}: expected {}, got {}", role, kind_name(kind), kind_name(v->kind)));
    return v;
  }

  void memo_put(uint64_t index) { memo_[index] = top(); }
  void memo_get(uint64_t index) {
    const auto it = memo_.find(index);
    if (it == memo_.end()) fail(op_pos_, fmt::format("memo entry {} was never stored", index));
    push(it->second);
  }

  void dict_set(Value* dict, Value* key, Value* value) {
    std::string id;
    if (key->kind == Value::Kind::kString) id = "s" + key->s;
    if (key->kind == Value::Kind::kInt || key->kind == Value::Kind::kBool) id = "i" + std::to_string(key->i);
    if (!id.empty()) {
      const auto [it, inserted] = dict->index.emplace(id, dict->entries.size());
      if (!inserted) {  // Python keeps the first position and the last value
        dict->entries[it->second].second = value;
        return;
      }
    }
    dict->entries.emplace_back(key, value);
  }

  Value* tuple(std::vector<Value*> items) {
    Value* out = make(Value::Kind::kTuple);
    out->items = std::move(items);
    return out;
  }

  Value* global(const std::string& module, const std::string& name) {
    const auto info = allowed_global(module, name);
    if (!info) {
      fail(op_pos_,
           fmt::format("global '{}.{}' is not allowed (it could run code in Python; a torch.save of tensors "
                       "needs only collections.OrderedDict, torch._utils._rebuild_tensor_v2 / "
                       "_rebuild_parameter and torch.*Storage: save the state dict alone, or safetensors)",
                       module, name));
    }
    Value* out = make(Value::Kind::kGlobal);
    out->s = module + "." + name;
    out->callable = info->callable;
    out->storage_dtype = info->storage_dtype;
    return out;
  }

  // ('storage', torch.<T>Storage, key, location, numel)
  Value* persistent_load(Value* pid) {
    const bool shape_ok = pid->kind == Value::Kind::kTuple && pid->items.size() == 5 &&
                          pid->items[0]->kind == Value::Kind::kString && pid->items[0]->s == "storage";
    if (!shape_ok) {
      fail(op_pos_, "BINPERSID: expected a ('storage', storage class, key, location, numel) tuple");
    }
    const Value* type = pid->items[1];
    if (type->kind != Value::Kind::kGlobal || !type->storage_dtype) {
      fail(op_pos_, "BINPERSID: the storage type is not one of torch.<T>Storage");
    }
    const Value* key = expect(pid->items[2], Value::Kind::kString, "BINPERSID storage key");
    expect(pid->items[3], Value::Kind::kString, "BINPERSID storage location");
    const Value* numel = expect(pid->items[4], Value::Kind::kInt, "BINPERSID storage numel");
    if (numel->i < 0) fail(op_pos_, fmt::format("BINPERSID: storage '{}' has numel {}", key->s, numel->i));
    auto [it, inserted] = storages_.try_emplace(key->s, Storage{key->s, *type->storage_dtype, numel->i});
    if (!inserted && (it->second.dtype != *type->storage_dtype || it->second.numel != numel->i)) {
      fail(op_pos_,
           fmt::format("BINPERSID: storage '{}' appears as {} x {} and as {} x {}", key->s, it->second.numel,
                       c10::toString(it->second.dtype), numel->i, c10::toString(*type->storage_dtype)));
    }
    Value* out = make(Value::Kind::kStorage);
    out->storage = &it->second;
    return out;
  }

  std::vector<int64_t> int_tuple(const Value* v, const char* role) {
    if (v->kind != Value::Kind::kTuple) fail(op_pos_, fmt::format("{}: expected a tuple of ints", role));
    std::vector<int64_t> out;
    for (const Value* item : v->items) {
      if (item->kind != Value::Kind::kInt || item->i < 0) {
        fail(op_pos_, fmt::format("{}: expected non-negative ints", role));
      }
      out.push_back(item->i);
    }
    return out;
  }

  Value* rebuild_tensor(const std::vector<Value*>& args) {
    if (args.size() != 6 && args.size() != 7) {
      fail(op_pos_, fmt::format("_rebuild_tensor_v2: expected 6 or 7 arguments, got {}", args.size()));
    }
    const Value* storage = expect(args[0], Value::Kind::kStorage, "_rebuild_tensor_v2 storage");
    const Value* offset = expect(args[1], Value::Kind::kInt, "_rebuild_tensor_v2 storage_offset");
    Value* out = make(Value::Kind::kTensor);
    out->storage = storage->storage;
    out->offset = offset->i;
    out->sizes = int_tuple(args[2], "_rebuild_tensor_v2 size");
    out->strides = int_tuple(args[3], "_rebuild_tensor_v2 stride");
    if (args.size() == 7) {
      const Value* metadata = args[6];
      const bool empty = metadata->kind == Value::Kind::kNone ||
                         (metadata->kind == Value::Kind::kDict && metadata->entries.empty());
      if (!empty) fail(op_pos_, "_rebuild_tensor_v2: tensor metadata (conj / neg bits) is not supported");
    }
    if (out->offset < 0 || out->sizes.size() != out->strides.size()) {
      fail(op_pos_, fmt::format("_rebuild_tensor_v2: {} sizes, {} strides, offset {}", out->sizes.size(),
                                out->strides.size(), out->offset));
    }
    // The view's last element must lie inside the storage (no overflow on hostile values).
    bool empty = false;
    for (const int64_t s : out->sizes) empty = empty || s == 0;
    if (!empty) {
      int64_t last = out->offset;
      for (size_t d = 0; d < out->sizes.size(); ++d) {
        int64_t span = 0;
        if (__builtin_mul_overflow(out->sizes[d] - 1, out->strides[d], &span) ||
            __builtin_add_overflow(last, span, &last)) {
          fail(op_pos_, "_rebuild_tensor_v2: size / stride overflow");
        }
      }
      if (last >= out->storage->numel) {
        fail(op_pos_,
             fmt::format("_rebuild_tensor_v2: the view (offset {}, size {}, stride {}) reaches element "
                         "{} of storage '{}' which has {}",
                         out->offset, fmt::join(out->sizes, "x"), fmt::join(out->strides, ","), last,
                         out->storage->key, out->storage->numel));
      }
    }
    return out;
  }

  Value* reduce(Value* callable, Value* args) {
    if (callable->kind != Value::Kind::kGlobal || callable->callable == Callable::kNone) {
      fail(op_pos_,
           fmt::format("REDUCE: '{}' is not callable here",
                       callable->kind == Value::Kind::kGlobal ? callable->s : kind_name(callable->kind)));
    }
    expect(args, Value::Kind::kTuple, "REDUCE arguments");
    const auto& a = args->items;
    const auto arity = [&](size_t n) {
      if (a.size() != n)
        fail(op_pos_, fmt::format("{}: expected {} arguments, got {}", callable->s, n, a.size()));
    };
    switch (callable->callable) {
      case Callable::kOrderedDict: {
        Value* out = make(Value::Kind::kDict);
        if (a.empty()) return out;
        arity(1);
        if (a[0]->kind != Value::Kind::kList && a[0]->kind != Value::Kind::kTuple) {
          fail(op_pos_, "collections.OrderedDict: expected a list of (key, value) pairs");
        }
        for (Value* pair : a[0]->items) {
          if ((pair->kind != Value::Kind::kTuple && pair->kind != Value::Kind::kList) ||
              pair->items.size() != 2) {
            fail(op_pos_, "collections.OrderedDict: expected (key, value) pairs");
          }
          dict_set(out, pair->items[0], pair->items[1]);
        }
        return out;
      }
      case Callable::kRebuildTensorV2: return rebuild_tensor(a);
      case Callable::kRebuildParameter:
        arity(3);
        return expect(a[0], Value::Kind::kTensor, "_rebuild_parameter data");
      case Callable::kRebuildParameterWithState:
        arity(4);
        return expect(a[0], Value::Kind::kTensor, "_rebuild_parameter_with_state data");
      case Callable::kRestoreTypeTag: arity(2); return a[0];
      case Callable::kBuildList: arity(1); return expect(a[0], Value::Kind::kList, callable->s.c_str());
      case Callable::kTorchSize: arity(1); return expect(a[0], Value::Kind::kTuple, "torch.Size");
      case Callable::kCodecsEncode: {
        if (a.empty() || a[0]->kind != Value::Kind::kString) fail(op_pos_, "_codecs.encode: expected a str");
        Value* out = make(Value::Kind::kBytes);
        out->s = a[0]->s;
        return out;
      }
      case Callable::kNone: break;
    }
    fail(op_pos_, "REDUCE: unreachable");
  }

  void step(uint8_t op) {
    switch (op) {
      case 0x80: {  // PROTO
        const uint64_t proto = le(1);
        if (proto < 2 || proto > 5) fail(op_pos_, fmt::format("pickle protocol {} (2-5 are read)", proto));
        return;
      }
      case 0x95:  // FRAME: framing only groups the opcodes that follow
        le(8);
        return;
      case '(': marks_.push_back(stack_.size()); return;  // MARK
      case '0': pop(); return;                            // POP
      case '1': pop_mark(); return;                       // POP_MARK
      case '2': push(top()); return;                      // DUP
      case 'N': push(make(Value::Kind::kNone)); return;   // NONE
      case 0x88:                                          // NEWTRUE
      case 0x89: {                                        // NEWFALSE
        Value* v = make(Value::Kind::kBool);
        v->i = op == 0x88;
        push(v);
        return;
      }
      case 'J': push(make_int(static_cast<int32_t>(static_cast<uint32_t>(le(4))))); return;  // BININT
      case 'K': push(make_int(static_cast<int64_t>(le(1)))); return;                         // BININT1
      case 'M': push(make_int(static_cast<int64_t>(le(2)))); return;                         // BININT2
      case 0x8a: {  // LONG1: n bytes, little-endian two's complement
        const uint64_t n = le(1);
        const uint8_t* p = take(n);
        if (n > 8) {
          push(make(Value::Kind::kBigInt));
          return;
        }
        uint64_t v = 0;
        for (uint64_t k = n; k-- > 0;) v = (v << 8) | p[k];
        if (n > 0 && n < 8 && (p[n - 1] & 0x80)) v |= ~uint64_t{0} << (8 * n);  // sign-extend
        push(make_int(static_cast<int64_t>(v)));
        return;
      }
      case 'G': {  // BINFLOAT: 8 bytes big-endian IEEE 754
        const uint8_t* p = take(8);
        uint64_t bits = 0;
        for (int k = 0; k < 8; ++k) bits = (bits << 8) | p[k];
        Value* v = make(Value::Kind::kFloat);
        std::memcpy(&v->f, &bits, sizeof(bits));
        push(v);
        return;
      }
      case 'X': push(make_string(Value::Kind::kString, le(4))); return;   // BINUNICODE
      case 0x8c: push(make_string(Value::Kind::kString, le(1))); return;  // SHORT_BINUNICODE
      case 0x8d: push(make_string(Value::Kind::kString, le(8))); return;  // BINUNICODE8
      case 'C': push(make_string(Value::Kind::kBytes, le(1))); return;    // SHORT_BINBYTES
      case 'B': push(make_string(Value::Kind::kBytes, le(4))); return;    // BINBYTES
      case 0x8e: push(make_string(Value::Kind::kBytes, le(8))); return;   // BINBYTES8
      case ')': push(tuple({})); return;                                  // EMPTY_TUPLE
      case 't': push(tuple(pop_mark())); return;                          // TUPLE
      case 0x85:                                                          // TUPLE1
      case 0x86:                                                          // TUPLE2
      case 0x87: {                                                        // TUPLE3
        const size_t n = op - 0x84u;
        std::vector<Value*> items(n);
        for (size_t k = n; k-- > 0;) items[k] = pop();
        push(tuple(std::move(items)));
        return;
      }
      case ']': push(make(Value::Kind::kList)); return;  // EMPTY_LIST
      case 'l': {                                        // LIST
        Value* v = make(Value::Kind::kList);
        v->items = pop_mark();
        push(v);
        return;
      }
      case 'a': {  // APPEND
        Value* item = pop();
        expect(top(), Value::Kind::kList, "APPEND target")->items.push_back(item);
        return;
      }
      case 'e': {  // APPENDS
        auto items = pop_mark();
        Value* list = expect(top(), Value::Kind::kList, "APPENDS target");
        list->items.insert(list->items.end(), items.begin(), items.end());
        return;
      }
      case '}': push(make(Value::Kind::kDict)); return;  // EMPTY_DICT
      case 'd': {                                        // DICT
        auto items = pop_mark();
        if (items.size() % 2) fail(op_pos_, "DICT: odd number of items");
        Value* v = make(Value::Kind::kDict);
        for (size_t k = 0; k < items.size(); k += 2) dict_set(v, items[k], items[k + 1]);
        push(v);
        return;
      }
      case 's': {  // SETITEM
        Value* value = pop();
        Value* key = pop();
        dict_set(expect(top(), Value::Kind::kDict, "SETITEM target"), key, value);
        return;
      }
      case 'u': {  // SETITEMS
        auto items = pop_mark();
        if (items.size() % 2) fail(op_pos_, "SETITEMS: odd number of items");
        Value* dict = expect(top(), Value::Kind::kDict, "SETITEMS target");
        for (size_t k = 0; k < items.size(); k += 2) dict_set(dict, items[k], items[k + 1]);
        return;
      }
      case 'q': memo_put(le(1)); return;          // BINPUT
      case 'r': memo_put(le(4)); return;          // LONG_BINPUT
      case 0x94: memo_put(memo_.size()); return;  // MEMOIZE
      case 'h': memo_get(le(1)); return;          // BINGET
      case 'j': memo_get(le(4)); return;          // LONG_BINGET
      case 'c': {                                 // GLOBAL "module\nname\n"
        const std::string module = line();
        const std::string name = line();
        push(global(module, name));
        return;
      }
      case 0x93: {  // STACK_GLOBAL
        Value* name = expect(pop(), Value::Kind::kString, "STACK_GLOBAL name");
        Value* module = expect(pop(), Value::Kind::kString, "STACK_GLOBAL module");
        push(global(module->s, name->s));
        return;
      }
      case 'R': {  // REDUCE
        Value* args = pop();
        Value* callable = pop();
        push(reduce(callable, args));
        return;
      }
      case 'b': {  // BUILD: only OrderedDict attributes (state_dict()._metadata), ignored
        Value* state = pop();
        const Value* target = top();
        if (target->kind != Value::Kind::kDict) {
          fail(op_pos_,
               fmt::format("BUILD on a {} (only a dict's attributes are accepted)", kind_name(target->kind)));
        }
        (void)state;
        return;
      }
      case 'Q': push(persistent_load(pop())); return;  // BINPERSID
      default: break;
    }
    const char* name = refused_opcode_name(op);
    if (name) {
      fail(op_pos_,
           fmt::format("opcode {} (0x{:02x}) is not supported (only what torch.save of dicts of tensors "
                       "produces)",
                       name, op));
    }
    fail(op_pos_, fmt::format("unknown opcode 0x{:02x}", op));
  }

  const uint8_t* data_;
  size_t size_;
  std::string what_;
  size_t pos_ = 0;
  size_t op_pos_ = 0;
  std::deque<Value> values_;  // owns every value (stable addresses; cycles are harmless)
  std::vector<Value*> stack_;
  std::vector<size_t> marks_;  // stack sizes at each MARK
  std::unordered_map<uint64_t, Value*> memo_;
  std::map<std::string, Storage> storages_;  // by key (stable addresses)
};

// ---------------------------------------------------------------------------------------------
// Flattening

using Leaves = std::vector<std::pair<std::string, const Value*>>;

bool holds_tensor(const Value* v, int depth) {
  if (depth > kMaxDepth) return true;  // reported by flatten
  switch (v->kind) {
    case Value::Kind::kTensor: return true;
    case Value::Kind::kDict:
      for (const auto& [k, item] : v->entries) {
        if (holds_tensor(item, depth + 1)) return true;
      }
      return false;
    case Value::Kind::kList:
    case Value::Kind::kTuple:
      for (const Value* item : v->items) {
        if (holds_tensor(item, depth + 1)) return true;
      }
      return false;
    default: return false;
  }
}

void flatten(const Value* v, const std::string& name, int depth, Leaves* out, const std::string& what) {
  FLUXVLA_THROW_UNLESS(depth <= kMaxDepth, FormatError,
                       "{}: nested deeper than {} levels (or cyclic) at '{}'", what, kMaxDepth, name);
  const auto join = [&](const std::string& key) { return name.empty() ? key : name + "." + key; };
  switch (v->kind) {
    case Value::Kind::kTensor: out->emplace_back(name, v); return;
    case Value::Kind::kDict:
      for (const auto& [key, item] : v->entries) {
        std::string key_name;
        if (key->kind == Value::Kind::kString) {
          key_name = key->s;
        } else if (key->kind == Value::Kind::kInt) {
          key_name = std::to_string(key->i);
        } else {
          FLUXVLA_THROW_UNLESS(!holds_tensor(item, depth + 1), FormatError,
                               "{}: a dict under '{}' has a {} key holding tensors (str or int keys only)",
                               what, name, kind_name(key->kind));
          continue;
        }
        flatten(item, join(key_name), depth + 1, out, what);
      }
      return;
    case Value::Kind::kList:
    case Value::Kind::kTuple:
      for (size_t k = 0; k < v->items.size(); ++k)
        flatten(v->items[k], join(std::to_string(k)), depth + 1, out, what);
      return;
    default: return;  // non-tensor leaves (epoch, strings, None, dtypes) carry no weights
  }
}

std::string read_record_text(caffe2::serialize::PyTorchStreamReader& zip, const std::string& name) {
  const auto [ptr, size] = zip.getRecord(name);
  return std::string(static_cast<const char*>(ptr.get()), size);
}

}  // namespace

TorchFileKind classify_torch_file(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  FLUXVLA_THROW_UNLESS(in.good(), IoError, "{}: cannot open: {}", path.string(), std::strerror(errno));
  char head[16] = {};
  in.read(head, sizeof(head));
  const auto got = static_cast<size_t>(in.gcount());
  // Legacy torch.save: PROTO n, then the magic number 0x1950a86a20f9469cfc6c as LONG1 (10 bytes).
  static const unsigned char legacy[] = {0x8a, 0x0a, 0x6c, 0xfc, 0x9c, 0x46,
                                         0xf9, 0x20, 0x6a, 0xa8, 0x50, 0x19};
  if (got >= 2 + sizeof(legacy) && static_cast<unsigned char>(head[0]) == 0x80 &&
      std::memcmp(head + 2, legacy, sizeof(legacy)) == 0) {
    return TorchFileKind::kLegacy;
  }
  if (got < 4 || std::memcmp(head, "PK\x03\x04", 4) != 0) return TorchFileKind::kNotZip;
  in.close();
  const auto zip = open_zip(path);
  try {
    if (zip->hasRecord("constants.pkl")) return TorchFileKind::kTorchScript;
    return zip->hasRecord("data.pkl") ? TorchFileKind::kPickle : TorchFileKind::kOtherZip;
  } catch (const c10::Error& e) {
    throw FormatError(fmt::format("{}: {}", path.string(), first_line(e.what_without_backtrace())));
  }
}

StateDict read_torch_pickle(const fs::path& path) {
  const std::string what = path.string();
  const auto zip = open_zip(path);
  const auto zip_error = [&](const c10::Error& e, const std::string& record) {
    return FormatError(
        fmt::format("{}: record '{}': {}", what, record, first_line(e.what_without_backtrace())));
  };
  try {
    if (zip->hasRecord("byteorder")) {
      std::string order = read_record_text(*zip, "byteorder");
      while (!order.empty() && std::isspace(static_cast<unsigned char>(order.back()))) order.pop_back();
      FLUXVLA_THROW_UNLESS(order == "little", FormatError,
                           "{}: byteorder '{}': only little-endian checkpoints are read", what, order);
    }
  } catch (const c10::Error& e) {
    throw zip_error(e, "byteorder");
  }
  FLUXVLA_THROW_UNLESS(zip->hasRecord("data.pkl"), FormatError, "{}: no data.pkl record", what);
  at::DataPtr pickle;
  size_t pickle_size = 0;
  try {
    std::tie(pickle, pickle_size) = zip->getRecord("data.pkl");
  } catch (const c10::Error& e) {
    throw zip_error(e, "data.pkl");
  }
  Unpickler unpickler(static_cast<const uint8_t*>(pickle.get()), pickle_size, what + ": data.pkl");
  const Value* root = unpickler.load();
  FLUXVLA_THROW_UNLESS(root->kind != Value::Kind::kTensor, FormatError,
                       "{}: holds a single tensor, not a dict of named tensors", what);
  Leaves leaves;
  flatten(root, "", 0, &leaves, unpickler.what());
  std::unordered_set<std::string> names;
  for (const auto& [name, v] : leaves) {
    FLUXVLA_THROW_UNLESS(names.insert(name).second, FormatError, "{}: two tensors are both named '{}'", what,
                         name);
  }

  // Each storage record is read once, for every tensor that views it, then released.
  std::vector<const Storage*> order;
  std::unordered_map<const Storage*, std::vector<size_t>> users;
  for (size_t k = 0; k < leaves.size(); ++k) {
    auto& list = users[leaves[k].second->storage];
    if (list.empty()) order.push_back(leaves[k].second->storage);
    list.push_back(k);
  }
  StateDict out(leaves.size());
  for (const Storage* storage : order) {
    const auto& first = leaves[users[storage].front()].first;
    const std::string record = "data/" + storage->key;
    at::DataPtr bytes;
    size_t nbytes = 0;
    try {
      FLUXVLA_THROW_UNLESS(zip->hasRecord(record), FormatError,
                           "{}: storage record '{}' (of tensor '{}') is missing from the archive", what,
                           record, first);
      std::tie(bytes, nbytes) = zip->getRecord(record);
    } catch (const c10::Error& e) {
      throw zip_error(e, record);
    }
    size_t want = 0;
    const bool overflow =
        __builtin_mul_overflow(static_cast<size_t>(storage->numel), c10::elementSize(storage->dtype), &want);
    FLUXVLA_THROW_UNLESS(!overflow && nbytes == want, FormatError,
                         "{}: storage record '{}' (of tensor '{}') has {} bytes, expected {} x {}", what,
                         record, first, nbytes, storage->numel, c10::toString(storage->dtype));
    const auto options = torch::TensorOptions().dtype(storage->dtype);
    const torch::Tensor base = storage->numel ? torch::from_blob(bytes.get(), {storage->numel}, options)
                                              : torch::empty({0}, options);
    const auto& viewers = users[storage];
    for (const size_t k : viewers) {
      const Value* t = leaves[k].second;
      const auto view = base.as_strided(t->sizes, t->strides, t->offset);
      if (viewers.size() == 1 && t->offset == 0 && view.numel() == storage->numel && view.is_contiguous() &&
          storage->numel > 0) {
        // The common case (one tensor, its whole storage, contiguous): keep the record's buffer.
        auto owner = std::make_shared<at::DataPtr>(std::move(bytes));
        out[k] = {leaves[k].first, torch::from_blob(
                                       owner->get(), t->sizes, [owner](void*) {}, options)};
      } else {
        out[k] = {leaves[k].first, view.clone(at::MemoryFormat::Contiguous)};
      }
    }
  }
  return out;
}

}  // namespace fluxvla::models
