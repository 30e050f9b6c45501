// libfluxvla_sentencepiece.so: a C interface to libsentencepiece, loaded by
// sentencepiece_tokenizer.cc with dlopen(RTLD_LOCAL | RTLD_DEEPBIND).
//
// Why a separate shared object: Debian's libsentencepiece.so.0 exports the symbols of the
// protobuf-lite copy it bundles. In a process that also loads libprotobuf.so (libtorch does),
// the two interpose each other's symbols and libprotobuf crashes in its static initializers.
// Loaded locally and deep-bound, this object and libsentencepiece resolve protobuf within
// themselves and never enter the global symbol scope. Errors are returned as text in `err`.
#include <sentencepiece_processor.h>

#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

namespace {

void set_error(char* err, size_t len, const std::string& message) {
  if (err == nullptr || len == 0) return;
  std::strncpy(err, message.c_str(), len - 1);
  err[len - 1] = '\0';
}

}  // namespace

extern "C" {

__attribute__((visibility("default"))) void* fxspm_load(const char* path, char* err, size_t err_len) {
  auto* p = new sentencepiece::SentencePieceProcessor();
  const auto status = p->Load(path);
  if (!status.ok()) {
    set_error(err, err_len, status.ToString());
    delete p;
    return nullptr;
  }
  return p;
}

__attribute__((visibility("default"))) void fxspm_free(void* handle) {
  delete static_cast<sentencepiece::SentencePieceProcessor*>(handle);
}

__attribute__((visibility("default"))) int fxspm_piece_size(void* handle) {
  return static_cast<sentencepiece::SentencePieceProcessor*>(handle)->GetPieceSize();
}

// which: 0 bos, 1 eos, 2 pad, 3 unk
__attribute__((visibility("default"))) int fxspm_special_id(void* handle, int which) {
  auto* p = static_cast<sentencepiece::SentencePieceProcessor*>(handle);
  switch (which) {
    case 0: return p->bos_id();
    case 1: return p->eos_id();
    case 2: return p->pad_id();
    default: return p->unk_id();
  }
}

// *ids is malloc'd (free with fxspm_free_buffer). Returns 0 on success.
__attribute__((visibility("default"))) int fxspm_encode(void* handle, const char* text, size_t text_len,
                                                        int** ids, size_t* count, char* err, size_t err_len) {
  std::vector<int> out;
  const auto status =
      static_cast<sentencepiece::SentencePieceProcessor*>(handle)->Encode(std::string(text, text_len), &out);
  if (!status.ok()) {
    set_error(err, err_len, status.ToString());
    return 1;
  }
  *count = out.size();
  *ids = static_cast<int*>(std::malloc(std::max<size_t>(1, out.size()) * sizeof(int)));
  if (!out.empty()) std::memcpy(*ids, out.data(), out.size() * sizeof(int));
  return 0;
}

// *text is malloc'd. Returns 0 on success.
__attribute__((visibility("default"))) int fxspm_decode(void* handle, const int* ids, size_t count,
                                                        char** text, size_t* text_len, char* err,
                                                        size_t err_len) {
  std::string out;
  const auto status = static_cast<sentencepiece::SentencePieceProcessor*>(handle)->Decode(
      std::vector<int>(ids, ids + count), &out);
  if (!status.ok()) {
    set_error(err, err_len, status.ToString());
    return 1;
  }
  *text_len = out.size();
  *text = static_cast<char*>(std::malloc(out.size() + 1));
  std::memcpy(*text, out.c_str(), out.size() + 1);
  return 0;
}

__attribute__((visibility("default"))) char* fxspm_id_to_piece(void* handle, int id, size_t* len) {
  const std::string piece = static_cast<sentencepiece::SentencePieceProcessor*>(handle)->IdToPiece(id);
  *len = piece.size();
  char* out = static_cast<char*>(std::malloc(piece.size() + 1));
  std::memcpy(out, piece.c_str(), piece.size() + 1);
  return out;
}

__attribute__((visibility("default"))) void fxspm_free_buffer(void* buffer) { std::free(buffer); }

}  // extern "C"
