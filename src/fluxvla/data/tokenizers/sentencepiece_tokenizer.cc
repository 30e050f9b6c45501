#include "fluxvla/data/tokenizers/sentencepiece_tokenizer.h"

#include <fmt/format.h>
#include <sentencepiece_processor.h>

#include "fluxvla/core/error.h"

namespace fluxvla::data {

struct SentencePieceTokenizer::Impl {
  std::filesystem::path file;
  sentencepiece::SentencePieceProcessor processor;
  int64_t size = 0;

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
  const sentencepiece::util::Status status = impl->processor.Load(impl->file.string());
  if (!status.ok()) {
    throw FormatError(
        fmt::format("{}: not a valid SentencePiece model: {}", impl->file.string(), status.ToString()));
  }
  impl->size = impl->processor.GetPieceSize();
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
  std::vector<int> raw;
  const sentencepiece::util::Status status = m.processor.Encode(text, &raw);
  if (!status.ok()) {
    throw InvalidArgument(fmt::format("{}: cannot encode text: {}", m.file.string(), status.ToString()));
  }
  std::vector<int64_t> ids;
  ids.reserve(raw.size() + 2);
  if (add_bos) ids.push_back(*bos);
  ids.insert(ids.end(), raw.begin(), raw.end());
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
  std::string text;
  const sentencepiece::util::Status status = m.processor.Decode(raw, &text);
  if (!status.ok()) {
    throw InvalidArgument(fmt::format("{}: cannot decode ids: {}", m.file.string(), status.ToString()));
  }
  return text;
}

std::string SentencePieceTokenizer::id_to_piece(int64_t id) const {
  if (id < 0 || id >= impl_->size) {
    throw InvalidArgument(
        fmt::format("{}: unknown token id {} (vocab_size {})", impl_->file.string(), id, impl_->size));
  }
  return impl_->processor.IdToPiece(static_cast<int>(id));
}

int64_t SentencePieceTokenizer::vocab_size() const { return impl_->size; }
std::optional<int64_t> SentencePieceTokenizer::bos_id() const {
  return impl_->id_or_none(impl_->processor.bos_id());
}
std::optional<int64_t> SentencePieceTokenizer::eos_id() const {
  return impl_->id_or_none(impl_->processor.eos_id());
}
std::optional<int64_t> SentencePieceTokenizer::pad_id() const {
  return impl_->id_or_none(impl_->processor.pad_id());
}
std::vector<std::filesystem::path> SentencePieceTokenizer::asset_files() const { return {impl_->file}; }

}  // namespace fluxvla::data
