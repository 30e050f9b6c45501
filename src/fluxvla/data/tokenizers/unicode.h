// Unicode helpers for the in-house tokenizers: UTF-8 decoding/encoding, the character classes of
// the pre-tokenizer regexes (\p{L}, \p{N}, \s) and NFC normalization.
//
// Classes follow what HF `tokenizers` (Oniguruma regexes, Rust char methods) uses:
// - is_letter: general category L* (Lu Ll Lt Lm Lo); is_number: N* (Nd Nl No).
// - is_whitespace: Oniguruma's Unicode \s = U+0009..U+000D, U+0085 and categories Zs/Zl/Zp; this
//   equals the White_Space property and Rust's char::is_whitespace. (Python's str.isspace also
//   accepts U+001C..U+001F; we do not.)
// The tables are generated from Python's unicodedata (kUnicodeVersion) by gen_unicode_tables.py.
// Thread-safety: all functions are pure.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>

namespace fluxvla::data::unicode {

// The Unicode version the tables were generated from (e.g. "14.0.0").
const char* tables_version();

bool is_letter(char32_t c);
bool is_number(char32_t c);
bool is_whitespace(char32_t c);
// Canonical combining class (0 for starters and unassigned code points).
int combining_class(char32_t c);

// Decodes strictly: throws InvalidArgument naming the byte offset on ill-formed UTF-8
// (overlong forms, surrogates, code points > U+10FFFF, truncated sequences).
std::u32string decode_utf8(std::string_view text);
void append_utf8(char32_t c, std::string* out);
std::string encode_utf8(std::u32string_view text);

// Replaces every maximal ill-formed subsequence with U+FFFD (the Unicode-recommended policy that
// Rust's String::from_utf8_lossy and Python's bytes.decode(errors="replace") implement).
std::string utf8_lossy(std::string_view bytes);

// Unicode Normalization Form C (canonical decomposition, canonical ordering, canonical
// composition, Hangul included). Text whose code points are all < U+0300 is returned unchanged
// without table look-ups.
std::u32string nfc(std::u32string_view text);

}  // namespace fluxvla::data::unicode
