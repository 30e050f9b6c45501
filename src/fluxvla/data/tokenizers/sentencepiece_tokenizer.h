// SentencePieceTokenizer (registry type "SentencePiece"): a SentencePiece `.model` file (unigram
// or BPE: Llama 2 / OpenVLA, PaliGemma / pi0, T5 style) through the system libsentencepiece.
//
// encode(text) = SentencePieceProcessor::Encode (the model's own normalizer, whitespace
// handling and byte fallback), then bos_id()/eos_id() when asked; this is what Python's
// `SentencePieceProcessor.encode(text, add_bos=..., add_eos=...)` returns.
// decode(ids) = SentencePieceProcessor::Decode (control tokens such as <s> decode to nothing);
// ids outside [0, vocab_size()) throw InvalidArgument.
// bos/eos/pad: the model's ids, nullopt where the model disables them (id -1).
//
// Errors at construction: IoError when the file is missing, FormatError naming the file when
// libsentencepiece cannot parse it. add_bos/add_eos on a model without BOS/EOS throw
// InvalidArgument.
// Thread-safety: the processor is immutable after loading; SentencePiece's Encode/Decode are const
// and safe to call concurrently.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "fluxvla/core/registry.h"
#include "fluxvla/data/tokenizers/tokenizer.h"

namespace fluxvla::data {

struct SentencePieceOptions {
  std::string model_path;  // the .model file (serialized ModelProto)

  template <class V>
  void visit(V& v) {
    v.required("model_path", &model_path, "SentencePiece .model file (e.g. tokenizer.model).");
  }
};

class SentencePieceTokenizer final : public Tokenizer {
 public:
  using Options = SentencePieceOptions;

  SentencePieceTokenizer(Options options, const BuildContext& ctx);
  explicit SentencePieceTokenizer(Options options);
  ~SentencePieceTokenizer() override;

  std::vector<int64_t> encode(std::string_view text, bool add_bos = false,
                              bool add_eos = false) const override;
  std::string decode(std::span<const int64_t> ids) const override;
  int64_t vocab_size() const override;
  std::optional<int64_t> bos_id() const override;
  std::optional<int64_t> eos_id() const override;
  std::optional<int64_t> pad_id() const override;
  std::vector<std::filesystem::path> asset_files() const override;

  // The piece string of an id (e.g. "▁pick"); throws InvalidArgument for unknown ids.
  std::string id_to_piece(int64_t id) const;

 private:
  struct Impl;
  std::unique_ptr<const Impl> impl_;
};

}  // namespace fluxvla::data
