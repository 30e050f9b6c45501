#include "fluxvla/data/tokenizers/pretokenizer.h"

#include "fluxvla/data/tokenizers/unicode.h"
#include "test_support.h"

namespace fluxvla::data {
namespace {

class PreTokenizerTest : public testing::FluxvlaTest {};

std::vector<std::string> split(std::string_view text, SplitPattern p) {
  std::vector<std::string> out;
  for (const auto& piece : split_by_pattern(unicode::decode_utf8(text), p))
    out.push_back(unicode::encode_utf8(piece));
  return out;
}

using V = std::vector<std::string>;

// Expected pieces are what HF `tokenizers` 0.23 returns for the same regex (pre_tokenize_str).
TEST_F(PreTokenizerTest, Gpt2Pattern) {
  EXPECT_EQ(split("Hello world's  end!!\n\n x", SplitPattern::kGpt2),
            (V{"Hello", " world", "'s", " ", " end", "!!", "\n\n", " x"}));
  EXPECT_EQ(split("pick up 12 cubes", SplitPattern::kGpt2), (V{"pick", " up", " 12", " cubes"}));
  EXPECT_EQ(split("a   ", SplitPattern::kGpt2), (V{"a", "   "}));
  EXPECT_EQ(split("IT'S", SplitPattern::kGpt2), (V{"IT", "'", "S"}));  // case-sensitive contractions
}

TEST_F(PreTokenizerTest, Qwen2Pattern) {
  EXPECT_EQ(split("it'\u017F IT'S x'll \v\x1cz \xC2\x85"
                  "a",
                  SplitPattern::kQwen2),
            (V{"it", "'\u017F", " IT", "'S", " x", "'ll", " ", "\v", "\x1cz", " ",
               "\xC2\x85"
               "a"}));
  EXPECT_EQ(split("put 123 blocks.\n\n  Next", SplitPattern::kQwen2),
            (V{"put", " ", "1", "2", "3", " blocks", ".\n\n", " ", " Next"}));
  EXPECT_EQ(split("a \n\t b", SplitPattern::kQwen2), (V{"a", " \n", "\t", " b"}));
  EXPECT_EQ(split("x 12345", SplitPattern::kLlama3), (V{"x", " ", "123", "45"}));
}

TEST_F(PreTokenizerTest, KnownRegexesRoundTrip) {
  for (SplitPattern p : {SplitPattern::kGpt2, SplitPattern::kQwen2, SplitPattern::kLlama3}) {
    EXPECT_EQ(split_pattern_from_regex(split_pattern_regex(p)), p);
  }
  EXPECT_FALSE(split_pattern_from_regex("\\w+"));
}

TEST_F(PreTokenizerTest, Digits) {
  auto pieces = [](std::string_view t, bool individual) {
    V out;
    for (const auto& p : split_digits(unicode::decode_utf8(t), individual))
      out.push_back(unicode::encode_utf8(p));
    return out;
  };
  EXPECT_EQ(pieces("a12\xC2\xB2"
                   "b",
                   true),
            (V{"a", "1", "2", "\xC2\xB2", "b"}));
  EXPECT_EQ(pieces("a12\xC2\xB2"
                   "b 45",
                   false),
            (V{"a", "12\xC2\xB2", "b ", "45"}));
}

}  // namespace
}  // namespace fluxvla::data
