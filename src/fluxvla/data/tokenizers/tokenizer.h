// Tokenizer: the registry category of text tokenizers (issue 5, "Tokenizers"). The Tokenize
// transform and the model layer hold one; the artifact copies its asset files.
//
// Contract:
// - encode() maps UTF-8 text to vocabulary ids; special tokens are added only as asked
//   (`add_bos` / `add_eos`), never implicitly. decode() is its inverse up to the model's
//   normalization (e.g. SentencePiece's whitespace handling); unknown ids throw InvalidArgument.
// - Ids are int64 in [0, vocab_size()).
// - asset_files() lists the files the tokenizer was built from, so an artifact can copy them
//   and rebuild the same tokenizer from its own directory.
// Thread-safety: encode/decode are const and safe to call concurrently (loader threads share
// one tokenizer).
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace fluxvla::data {

class Tokenizer {
 public:
  static constexpr std::string_view kRegistryCategory = "Tokenizer";

  virtual ~Tokenizer() = default;

  virtual std::vector<int64_t> encode(std::string_view text, bool add_bos = false,
                                      bool add_eos = false) const = 0;
  virtual std::string decode(std::span<const int64_t> ids) const = 0;
  virtual int64_t vocab_size() const = 0;
  virtual std::optional<int64_t> bos_id() const = 0;
  virtual std::optional<int64_t> eos_id() const = 0;
  virtual std::optional<int64_t> pad_id() const = 0;
  virtual std::vector<std::filesystem::path> asset_files() const = 0;
};

}  // namespace fluxvla::data
