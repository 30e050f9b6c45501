// ByteLevelBpeTokenizer (registry type "ByteLevelBPE"): HF `tokenizer.json` byte-level BPE
// (GPT-2, RoBERTa, SmolLM / SmolLM2, Qwen2 / Qwen2.5, Llama 3 style), written in-house.
//
// encode(text) reproduces `tokenizers.Tokenizer.encode(text, add_special_tokens=False).ids`:
//   1. added_tokens are matched first, leftmost-longest (those with normalized=false on the raw
//      text, the others after normalization); lstrip/rstrip absorb neighbouring whitespace.
//   2. normalizer: null or NFC (optionally inside a Sequence).
//   3. pre_tokenizer: ByteLevel (its use_regex = the GPT-2 regex, add_prefix_space), optionally
//      preceded, inside a Sequence, by Split (a known regex, behavior Isolated, see
//      pretokenizer.h) and/or Digits.
//   4. model BPE: vocab + merges ("a b" strings or [a, b] pairs); merges applied lowest rank
//      first, leftmost on ties; ignore_merges; unk_token for bytes missing from the vocab (HF
//      drops them when there is no unk_token, and so do we).
//   Then add_bos / add_eos prepend / append bos_id() / eos_id() (InvalidArgument if unset).
// decode(ids) reproduces `Tokenizer.decode(ids, skip_special_tokens=False)` with the ByteLevel
// decoder: each token's characters are mapped back to bytes (a token with a character outside the
// byte alphabet, e.g. an added token with a space, contributes its UTF-8 as is), and the bytes are
// decoded to UTF-8 with U+FFFD for ill-formed sequences. Unknown ids throw InvalidArgument.
// vocab_size() is 1 + the largest id of the vocab and the added tokens (ids in between that no
// token uses are rejected by decode).
// bos/eos/pad come from the options (token strings), else from tokenizer_config.json beside the
// tokenizer.json (keys bos_token / eos_token / pad_token, string or {"content": ...}).
//
// Errors at construction: IoError for a missing/unreadable file, FormatError naming the file and
// the JSON key for anything malformed or unsupported (e.g. `pre_tokenizer.pretokenizers[0].pattern:
// unsupported regex ...`). Text that is not valid UTF-8 throws InvalidArgument from encode().
// Thread-safety: immutable after construction; encode/decode are const and reentrant.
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

struct ByteLevelBpeOptions {
  std::string tokenizer_path;            // tokenizer.json, or a directory that holds one
  std::optional<std::string> bos_token;  // overrides tokenizer_config.json
  std::optional<std::string> eos_token;
  std::optional<std::string> pad_token;

  template <class V>
  void visit(V& v) {
    v.required("tokenizer_path", &tokenizer_path, "HF tokenizer.json (or the directory that holds it).");
    v.field("bos_token", &bos_token,
            "Token string of BOS (null: tokenizer_config.json's bos_token beside the file, if any).");
    v.field("eos_token", &eos_token,
            "Token string of EOS (null: tokenizer_config.json's eos_token, if any).");
    v.field("pad_token", &pad_token,
            "Token string of PAD (null: tokenizer_config.json's pad_token, if any).");
  }
};

class ByteLevelBpeTokenizer final : public Tokenizer {
 public:
  using Options = ByteLevelBpeOptions;

  ByteLevelBpeTokenizer(Options options, const BuildContext& ctx);
  explicit ByteLevelBpeTokenizer(Options options);
  ~ByteLevelBpeTokenizer() override;

  std::vector<int64_t> encode(std::string_view text, bool add_bos = false,
                              bool add_eos = false) const override;
  std::string decode(std::span<const int64_t> ids) const override;
  int64_t vocab_size() const override;
  std::optional<int64_t> bos_id() const override;
  std::optional<int64_t> eos_id() const override;
  std::optional<int64_t> pad_id() const override;
  std::vector<std::filesystem::path> asset_files() const override;

  // The id of a token string (added tokens first, then the BPE vocab), or nullopt.
  std::optional<int64_t> token_to_id(std::string_view token) const;
  // The token string of an id (in the byte alphabet for vocab tokens); throws InvalidArgument.
  const std::string& id_to_token(int64_t id) const;

 private:
  struct Impl;
  std::unique_ptr<const Impl> impl_;
};

}  // namespace fluxvla::data
