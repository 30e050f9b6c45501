#include "fluxvla/data/tokenizers/sentencepiece_tokenizer.h"

#include <dlfcn.h>
#include <unistd.h>

#include <cstdlib>
#include <mutex>

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::data {

namespace {

// The C interface of libfluxvla_sentencepiece.so (sentencepiece_shim.cc explains why it exists).
struct SpmApi {
  void* (*load)(const char*, char*, size_t) = nullptr;
  void (*free_handle)(void*) = nullptr;
  int (*piece_size)(void*) = nullptr;
  int (*special_id)(void*, int) = nullptr;
  int (*encode)(void*, const char*, size_t, int**, size_t*, char*, size_t) = nullptr;
  int (*decode)(void*, const int*, size_t, char**, size_t*, char*, size_t) = nullptr;
  char* (*id_to_piece)(void*, int, size_t*) = nullptr;
  void (*free_buffer)(void*) = nullptr;
};

// Candidates: $FLUXVLA_SENTENCEPIECE_SHIM, the build tree's copy, then beside the executable
// and in ../lib of it.
std::vector<std::filesystem::path> shim_candidates() {
  std::vector<std::filesystem::path> out;
  if (const char* env = std::getenv("FLUXVLA_SENTENCEPIECE_SHIM"); env != nullptr && *env != '\0')
    out.emplace_back(env);
#ifdef FLUXVLA_SENTENCEPIECE_SHIM_PATH
  out.emplace_back(FLUXVLA_SENTENCEPIECE_SHIM_PATH);
#endif
  std::error_code ec;
  const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    out.push_back(exe.parent_path() / "libfluxvla_sentencepiece.so");
    out.push_back(exe.parent_path().parent_path() / "lib" / "libfluxvla_sentencepiece.so");
  }
  return out;
}

const SpmApi& spm_api() {
  static SpmApi api;
  static std::string error;
  static std::once_flag once;
  std::call_once(once, [] {
    void* lib = nullptr;
    std::string tried;
    for (const auto& path : shim_candidates()) {
      tried += (tried.empty() ? "" : ", ") + path.string();
      lib = ::dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL | RTLD_DEEPBIND);
      if (lib != nullptr) break;
    }
    if (lib == nullptr) {
      error = fmt::format(
          "SentencePiece support library libfluxvla_sentencepiece.so not found (tried: {}; set "
          "FLUXVLA_SENTENCEPIECE_SHIM)",
          tried);
      return;
    }
    auto sym = [&](const char* name) {
      void* p = ::dlsym(lib, name);
      if (p == nullptr) error = fmt::format("libfluxvla_sentencepiece.so lacks {}", name);
      return p;
    };
    api.load = reinterpret_cast<decltype(api.load)>(sym("fxspm_load"));
    api.free_handle = reinterpret_cast<decltype(api.free_handle)>(sym("fxspm_free"));
    api.piece_size = reinterpret_cast<decltype(api.piece_size)>(sym("fxspm_piece_size"));
    api.special_id = reinterpret_cast<decltype(api.special_id)>(sym("fxspm_special_id"));
    api.encode = reinterpret_cast<decltype(api.encode)>(sym("fxspm_encode"));
    api.decode = reinterpret_cast<decltype(api.decode)>(sym("fxspm_decode"));
    api.id_to_piece = reinterpret_cast<decltype(api.id_to_piece)>(sym("fxspm_id_to_piece"));
    api.free_buffer = reinterpret_cast<decltype(api.free_buffer)>(sym("fxspm_free_buffer"));
  });
  if (!error.empty()) throw IoError(error);
  return api;
}

}  // namespace

struct SentencePieceTokenizer::Impl {
  std::filesystem::path file;
  void* handle = nullptr;
  int64_t size = 0;
  int bos = -1, eos = -1, pad = -1;

  ~Impl() {
    if (handle != nullptr) spm_api().free_handle(handle);
  }
  std::optional<int64_t> id_or_none(int id) const {
    return id >= 0 && id < size ? std::optional<int64_t>(id) : std::nullopt;
  }
};

SentencePieceTokenizer::SentencePieceTokenizer(Options options, const BuildContext&)
    : SentencePieceTokenizer(std::move(options)) {}

SentencePieceTokenizer::SentencePieceTokenizer(Options options) {
  auto impl = std::make_unique<Impl>();
  impl->file = options.model_path;
  std::error_code ec;
  if (!std::filesystem::is_regular_file(impl->file, ec)) {
    throw IoError(fmt::format("{}: no such file (model_path)", impl->file.string()));
  }
  const SpmApi& api = spm_api();
  char err[512] = {0};
  impl->handle = api.load(impl->file.c_str(), err, sizeof(err));
  if (impl->handle == nullptr) {
    throw FormatError(fmt::format("{}: not a valid SentencePiece model: {}", impl->file.string(), err));
  }
  impl->size = api.piece_size(impl->handle);
  impl->bos = api.special_id(impl->handle, 0);
  impl->eos = api.special_id(impl->handle, 1);
  impl->pad = api.special_id(impl->handle, 2);
  if (impl->size <= 0) throw FormatError(fmt::format("{}: the model has no pieces", impl->file.string()));
  impl_ = std::move(impl);
}

SentencePieceTokenizer::~SentencePieceTokenizer() = default;

std::vector<int64_t> SentencePieceTokenizer::encode(std::string_view text, bool add_bos, bool add_eos) const {
  const Impl& m = *impl_;
  const std::optional<int64_t> bos = bos_id(), eos = eos_id();
  if (add_bos && !bos)
    throw InvalidArgument(m.file.string() + ": add_bos requested but the model has no BOS");
  if (add_eos && !eos)
    throw InvalidArgument(m.file.string() + ": add_eos requested but the model has no EOS");
  const SpmApi& api = spm_api();
  int* raw = nullptr;
  size_t count = 0;
  char err[512] = {0};
  if (api.encode(m.handle, text.data(), text.size(), &raw, &count, err, sizeof(err)) != 0) {
    throw InvalidArgument(fmt::format("{}: cannot encode text: {}", m.file.string(), err));
  }
  std::vector<int64_t> ids;
  ids.reserve(count + 2);
  if (add_bos) ids.push_back(*bos);
  ids.insert(ids.end(), raw, raw + count);
  api.free_buffer(raw);
  if (add_eos) ids.push_back(*eos);
  return ids;
}

std::string SentencePieceTokenizer::decode(std::span<const int64_t> ids) const {
  const Impl& m = *impl_;
  std::vector<int> raw;
  raw.reserve(ids.size());
  for (int64_t id : ids) {
    if (id < 0 || id >= m.size) {
      throw InvalidArgument(
          fmt::format("{}: unknown token id {} (vocab_size {})", m.file.string(), id, m.size));
    }
    raw.push_back(static_cast<int>(id));
  }
  const SpmApi& api = spm_api();
  char* out = nullptr;
  size_t len = 0;
  char err[512] = {0};
  if (api.decode(m.handle, raw.data(), raw.size(), &out, &len, err, sizeof(err)) != 0) {
    throw InvalidArgument(fmt::format("{}: cannot decode ids: {}", m.file.string(), err));
  }
  std::string text(out, len);
  api.free_buffer(out);
  return text;
}

std::string SentencePieceTokenizer::id_to_piece(int64_t id) const {
  if (id < 0 || id >= impl_->size) {
    throw InvalidArgument(
        fmt::format("{}: unknown token id {} (vocab_size {})", impl_->file.string(), id, impl_->size));
  }
  size_t len = 0;
  char* piece = spm_api().id_to_piece(impl_->handle, static_cast<int>(id), &len);
  std::string out(piece, len);
  spm_api().free_buffer(piece);
  return out;
}

int64_t SentencePieceTokenizer::vocab_size() const { return impl_->size; }
std::optional<int64_t> SentencePieceTokenizer::bos_id() const { return impl_->id_or_none(impl_->bos); }
std::optional<int64_t> SentencePieceTokenizer::eos_id() const { return impl_->id_or_none(impl_->eos); }
std::optional<int64_t> SentencePieceTokenizer::pad_id() const { return impl_->id_or_none(impl_->pad); }
std::vector<std::filesystem::path> SentencePieceTokenizer::asset_files() const { return {impl_->file}; }

}  // namespace fluxvla::data
