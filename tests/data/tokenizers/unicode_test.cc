#include "fluxvla/data/tokenizers/unicode.h"

#include "fluxvla/core/error.h"
#include "test_support.h"

namespace fluxvla::data::unicode {
namespace {

class UnicodeTest : public testing::FluxvlaTest {};

TEST_F(UnicodeTest, ClassesMatchTheRegexCategories) {
  EXPECT_TRUE(is_letter(U'a'));
  EXPECT_TRUE(is_letter(U'\u00E9'));   // é
  EXPECT_TRUE(is_letter(U'\u4E2D'));   // 中 (Lo)
  EXPECT_TRUE(is_letter(U'\u02B0'));   // modifier letter (Lm)
  EXPECT_FALSE(is_letter(U'\u0301'));  // combining acute (Mn)
  EXPECT_FALSE(is_letter(U'1'));
  EXPECT_TRUE(is_number(U'7'));
  EXPECT_TRUE(is_number(U'\u00B2'));  // ² (No)
  EXPECT_TRUE(is_number(U'\u0663'));  // Arabic-Indic three (Nd)
  EXPECT_TRUE(is_number(U'\u216B'));  // Roman numeral twelve (Nl)
  EXPECT_FALSE(is_number(U'x'));
  for (char32_t c : {U' ', U'\t', U'\n', U'\v', U'\f', U'\r', U'\u0085', U'\u00A0', U'\u2003', U'\u3000'}) {
    EXPECT_TRUE(is_whitespace(c)) << static_cast<uint32_t>(c);
  }
  EXPECT_FALSE(is_whitespace(U'\u001C'));  // Python's isspace() says yes; Oniguruma's \s says no
  EXPECT_FALSE(is_whitespace(U'\u200B'));  // zero width space is Cf
  EXPECT_FALSE(is_letter(U'\U0001F600'));  // emoji
  EXPECT_FALSE(is_number(U'\U0001F600'));
  EXPECT_EQ(combining_class(U'\u0301'), 230);
  EXPECT_EQ(combining_class(U'a'), 0);
}

TEST_F(UnicodeTest, StrictDecodeNamesTheByte) {
  EXPECT_EQ(decode_utf8("a\xC3\xA9\xE4\xB8\xAD\xF0\x9F\x98\x80"),
            (std::u32string{U'a', 0xE9, 0x4E2D, 0x1F600}));
  FLUXVLA_EXPECT_THROW_WITH(decode_utf8("ab\xFF"), InvalidArgument, "byte 2");
  FLUXVLA_EXPECT_THROW_WITH(decode_utf8("\xC0\xAF"), InvalidArgument, "byte 0");      // overlong
  FLUXVLA_EXPECT_THROW_WITH(decode_utf8("\xED\xA0\x80"), InvalidArgument, "byte 1");  // surrogate
  FLUXVLA_EXPECT_THROW_WITH(decode_utf8("x\xE4\xB8"), InvalidArgument, "byte 1");     // truncated
  EXPECT_EQ(encode_utf8(decode_utf8("h\xC3\xA9llo \xF0\x9F\x98\x80")), "h\xC3\xA9llo \xF0\x9F\x98\x80");
}

TEST_F(UnicodeTest, LossyDecodeReplacesMaximalSubparts) {
  const std::string r = "\xEF\xBF\xBD";
  EXPECT_EQ(utf8_lossy("ok"), "ok");
  EXPECT_EQ(utf8_lossy("\xE4\xB8"), r);  // truncated 3-byte sequence: one replacement
  EXPECT_EQ(utf8_lossy("\xE4\xB8x"), r + "x");
  EXPECT_EQ(utf8_lossy("\xFF\xFE"), r + r);  // bytes that never start a sequence: one each
  EXPECT_EQ(utf8_lossy("\xF0\x9F\x98"), r);
  EXPECT_EQ(utf8_lossy("\xED\xA0\x80"), r + r + r);  // a surrogate: ED then two lone continuations
  EXPECT_EQ(utf8_lossy("a\xC3\xA9"), "a\xC3\xA9");
}

TEST_F(UnicodeTest, NfcComposesReordersAndHandlesHangul) {
  EXPECT_EQ(nfc(U"e\u0301"), U"\u00E9");
  EXPECT_EQ(nfc(U"\u212B"), U"\u00C5");               // Angstrom sign -> Å (singleton)
  EXPECT_EQ(nfc(U"a\u0307\u0323"), U"\u1EA1\u0307");  // reordered: dot below (220) before dot above (230)
  EXPECT_EQ(nfc(U"\u1100\u1161\u11A8"), U"\uAC01");   // conjoining jamo -> 각
  EXPECT_EQ(nfc(U"\uAC01"), U"\uAC01");
  EXPECT_EQ(nfc(U"\u0344"), U"\u0308\u0301");  // composition exclusion stays decomposed
  EXPECT_EQ(nfc(U"plain ascii"), U"plain ascii");
  EXPECT_EQ(nfc(U"\u00E9"), U"\u00E9");
}

}  // namespace
}  // namespace fluxvla::data::unicode
