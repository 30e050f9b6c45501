// Hand-written equivalents of the pre-tokenizer regexes that byte-level BPE tokenizers ship in
// tokenizer.json (no std::regex: it is slow and has no \p{L}). Each splitter reproduces the
// leftmost, first-alternative-wins (backtracking) semantics of the Oniguruma regex HF `tokenizers`
// runs, including the `\s+(?!\S)` look-ahead, with the classes of unicode.h.
//
//   kGpt2   's|'t|'re|'ve|'m|'ll|'d| ?\p{L}+| ?\p{N}+| ?[^\s\p{L}\p{N}]+|\s+(?!\S)|\s+
//           (ByteLevel's built-in regex: GPT-2, SmolLM, RoBERTa)
//   kQwen2  (?i:'s|'t|'re|'ve|'m|'ll|'d)|[^\r\n\p{L}\p{N}]?\p{L}+|\p{N}| ?[^\s\p{L}\p{N}]+[\r\n]*|
//           \s*[\r\n]+|\s+(?!\S)|\s+
//           (Qwen2 / Qwen2.5 Split pre-tokenizer; cl100k-style)
//   kLlama3 the kQwen2 pattern with \p{N}{1,3} instead of \p{N}
//
// Pieces are returned in order and cover the input exactly (every code point belongs to one of
// the alternatives, so Isolated splitting leaves no gaps).
// Thread-safety: pure functions.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace fluxvla::data {

enum class SplitPattern { kGpt2, kQwen2, kLlama3 };

// The pattern a tokenizer.json regex string denotes, or nullopt when it is not one we implement.
std::optional<SplitPattern> split_pattern_from_regex(std::string_view regex);
// The regex text of a pattern (as tokenizer.json writes it).
std::string_view split_pattern_regex(SplitPattern pattern);

// Splits `text` at the matches of `pattern` (HF SplitDelimiterBehavior::Isolated).
std::vector<std::u32string> split_by_pattern(std::u32string_view text, SplitPattern pattern);

// HF `Digits` pre-tokenizer: isolates \p{N} code points, one by one (individual_digits) or as runs.
std::vector<std::u32string> split_digits(std::u32string_view text, bool individual_digits);

}  // namespace fluxvla::data
