#include "fluxvla/data/tokenizers/pretokenizer.h"

#include "fluxvla/data/tokenizers/unicode.h"

namespace fluxvla::data {
namespace {

constexpr std::string_view kGpt2Regex =
    R"('s|'t|'re|'ve|'m|'ll|'d| ?\p{L}+| ?\p{N}+| ?[^\s\p{L}\p{N}]+|\s+(?!\S)|\s+)";
constexpr std::string_view kQwen2Regex =
    R"((?i:'s|'t|'re|'ve|'m|'ll|'d)|[^\r\n\p{L}\p{N}]?\p{L}+|\p{N}| ?[^\s\p{L}\p{N}]+[\r\n]*|\s*[\r\n]+|\s+(?!\S)|\s+)";
constexpr std::string_view kLlama3Regex =
    R"((?i:'s|'t|'re|'ve|'m|'ll|'d)|[^\r\n\p{L}\p{N}]?\p{L}+|\p{N}{1,3}| ?[^\s\p{L}\p{N}]+[\r\n]*|\s*[\r\n]+|\s+(?!\S)|\s+)";

using unicode::is_letter;
using unicode::is_number;
using unicode::is_whitespace;

bool is_other(char32_t c) { return !is_whitespace(c) && !is_letter(c) && !is_number(c); }
bool is_newline(char32_t c) { return c == '\r' || c == '\n'; }

// Case-insensitive match of one ASCII letter as Oniguruma's (?i) does it: ASCII case folding,
// plus U+017F LATIN SMALL LETTER LONG S folding to 's' (checked against `tokenizers` over every
// code point: it is the only non-ASCII character that matches any of the contraction letters).
bool fold_eq(char32_t c, char lower, bool ignore_case) {
  if (c == static_cast<char32_t>(lower)) return true;
  if (!ignore_case) return false;
  if (c == static_cast<char32_t>(lower - 'a' + 'A')) return true;
  return lower == 's' && c == 0x17F;
}

// 's|'t|'re|'ve|'m|'ll|'d : length of the match at i, 0 if none.
size_t match_contraction(std::u32string_view t, size_t i, bool ignore_case) {
  if (t[i] != '\'' || i + 1 >= t.size()) return 0;
  const char32_t a = t[i + 1];
  for (char one : {'s', 't', 'm', 'd'}) {
    if (fold_eq(a, one, ignore_case)) return 2;
  }
  if (i + 2 < t.size()) {
    const char32_t b = t[i + 2];
    if (fold_eq(a, 'r', ignore_case) && fold_eq(b, 'e', ignore_case)) return 3;
    if (fold_eq(a, 'v', ignore_case) && fold_eq(b, 'e', ignore_case)) return 3;
    if (fold_eq(a, 'l', ignore_case) && fold_eq(b, 'l', ignore_case)) return 3;
  }
  return 0;
}

template <class Pred>
size_t run(std::u32string_view t, size_t i, Pred pred) {
  size_t j = i;
  while (j < t.size() && pred(t[j])) ++j;
  return j - i;
}

// \s+(?!\S) then \s+ : the whitespace run, minus its last character when a non-space follows and
// the run is longer than one (the look-ahead backtracks one step); `\s+` takes what is left.
size_t match_whitespace_tail(std::u32string_view t, size_t i) {
  const size_t n = run(t, i, is_whitespace);
  if (n == 0) return 0;
  if (i + n == t.size() || n == 1) return n;
  return n - 1;
}

size_t match_gpt2(std::u32string_view t, size_t i) {
  if (size_t n = match_contraction(t, i, false)) return n;
  const size_t sp = t[i] == ' ' ? 1 : 0;  // the optional leading space of the next three
  if (i + sp < t.size()) {
    if (size_t n = run(t, i + sp, is_letter)) return sp + n;
    if (size_t n = run(t, i + sp, is_number)) return sp + n;
    if (size_t n = run(t, i + sp, is_other)) return sp + n;
  }
  return match_whitespace_tail(t, i);
}

size_t match_qwen2(std::u32string_view t, size_t i, size_t max_digits) {
  if (size_t n = match_contraction(t, i, true)) return n;
  // [^\r\n\p{L}\p{N}]?\p{L}+
  if (is_letter(t[i])) return run(t, i, is_letter);
  if (!is_newline(t[i]) && !is_number(t[i]) && i + 1 < t.size()) {
    if (size_t n = run(t, i + 1, is_letter)) return 1 + n;
  }
  // \p{N} or \p{N}{1,3}
  if (is_number(t[i])) {
    size_t n = 1;
    while (n < max_digits && i + n < t.size() && is_number(t[i + n])) ++n;
    return n;
  }
  // ` ?[^\s\p{L}\p{N}]+[\r\n]*`
  {
    const size_t sp = t[i] == ' ' ? 1 : 0;
    if (i + sp < t.size()) {
      if (size_t n = run(t, i + sp, is_other)) {
        return sp + n + run(t, i + sp + n, is_newline);
      }
    }
  }
  // \s*[\r\n]+ : ends right after the last newline of the whitespace run.
  const size_t ws = run(t, i, is_whitespace);
  for (size_t k = ws; k > 0; --k) {
    if (is_newline(t[i + k - 1])) return k;
  }
  return match_whitespace_tail(t, i);
}

}  // namespace

std::optional<SplitPattern> split_pattern_from_regex(std::string_view regex) {
  if (regex == kGpt2Regex) return SplitPattern::kGpt2;
  if (regex == kQwen2Regex) return SplitPattern::kQwen2;
  if (regex == kLlama3Regex) return SplitPattern::kLlama3;
  return std::nullopt;
}

std::string_view split_pattern_regex(SplitPattern pattern) {
  switch (pattern) {
    case SplitPattern::kGpt2: return kGpt2Regex;
    case SplitPattern::kQwen2: return kQwen2Regex;
    case SplitPattern::kLlama3: return kLlama3Regex;
  }
  return {};
}

std::vector<std::u32string> split_by_pattern(std::u32string_view text, SplitPattern pattern) {
  std::vector<std::u32string> out;
  size_t i = 0;
  while (i < text.size()) {
    size_t n = 0;
    switch (pattern) {
      case SplitPattern::kGpt2: n = match_gpt2(text, i); break;
      case SplitPattern::kQwen2: n = match_qwen2(text, i, 1); break;
      case SplitPattern::kLlama3: n = match_qwen2(text, i, 3); break;
    }
    if (n == 0) n = 1;  // unreachable for these patterns (they cover every class); keeps progress
    out.emplace_back(text.substr(i, n));
    i += n;
  }
  return out;
}

std::vector<std::u32string> split_digits(std::u32string_view text, bool individual_digits) {
  std::vector<std::u32string> out;
  size_t i = 0;
  while (i < text.size()) {
    size_t n;
    if (is_number(text[i])) {
      n = individual_digits ? 1 : run(text, i, is_number);
    } else {
      n = run(text, i, [](char32_t c) { return !is_number(c); });
    }
    out.emplace_back(text.substr(i, n));
    i += n;
  }
  return out;
}

}  // namespace fluxvla::data
