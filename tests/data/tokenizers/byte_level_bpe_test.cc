#include "fluxvla/data/tokenizers/byte_level_bpe.h"

#include <nlohmann/json.hpp>

#include "fluxvla/core/error.h"
#include "fluxvla/data/tokenizers/tokenizers.h"
#include "test_support.h"

namespace fluxvla::data {
namespace {

using json = nlohmann::json;

class ByteLevelBpeTest : public testing::FluxvlaTest {
 protected:
  // A tiny GPT-2 style tokenizer: the 256 byte characters (ids 0..255 in byte-alphabet order is not
  // needed; ids are assigned by a counter), a few merges, one added token.
  static json tiny() {
    json vocab = json::object();
    int next = 0;
    // GPT-2 byte alphabet: printable bytes map to themselves, the others to U+0100...
    int shifted = 256;
    for (int b = 0; b < 256; ++b) {
      const bool printable = (b >= '!' && b <= '~') || (b >= 0xA1 && b <= 0xAC) || (b >= 0xAE && b <= 0xFF);
      const char32_t c = printable ? static_cast<char32_t>(b) : static_cast<char32_t>(shifted++);
      std::string s;
      if (c < 0x80) {
        s.push_back(static_cast<char>(c));
      } else {
        s.push_back(static_cast<char>(0xC0 | (c >> 6)));
        s.push_back(static_cast<char>(0x80 | (c & 0x3F)));
      }
      vocab[s] = next++;
    }
    for (const char* t : {"pi", "ck", "pick", "\xC4\xA0u", "\xC4\xA0up"}) vocab[t] = next++;
    json root = {
        {"version", "1.0"},
        {"truncation", nullptr},
        {"padding", nullptr},
        {"added_tokens", json::array({{{"id", next},
                                       {"content", "<|endoftext|>"},
                                       {"single_word", false},
                                       {"lstrip", false},
                                       {"rstrip", false},
                                       {"normalized", false},
                                       {"special", true}}})},
        {"normalizer", nullptr},
        {"pre_tokenizer",
         {{"type", "ByteLevel"}, {"add_prefix_space", false}, {"trim_offsets", true}, {"use_regex", true}}},
        {"post_processor", nullptr},
        {"decoder",
         {{"type", "ByteLevel"}, {"add_prefix_space", true}, {"trim_offsets", true}, {"use_regex", true}}},
        {"model",
         {{"type", "BPE"},
          {"dropout", nullptr},
          {"unk_token", nullptr},
          {"continuing_subword_prefix", ""},
          {"end_of_word_suffix", ""},
          {"fuse_unk", false},
          {"byte_fallback", false},
          {"vocab", vocab},
          {"merges", json::array({"p i", json::array({"c", "k"}), "pi ck", "\xC4\xA0 u", "\xC4\xA0u p"})}}}};
    return root;
  }
  std::string write(const json& j, const std::string& name = "tokenizer.json") {
    return dir_.write(name, j.dump()).string();
  }
  static ByteLevelBpeTokenizer make(const std::string& path) {
    ByteLevelBpeOptions o;
    o.tokenizer_path = path;
    return ByteLevelBpeTokenizer(o);
  }
  testing::TempDir dir_;
};

TEST_F(ByteLevelBpeTest, EncodesMergesAndAddedTokensAndDecodes) {
  const std::string path = write(tiny());
  const ByteLevelBpeTokenizer tok = make(path);
  const int64_t pick = *tok.token_to_id("pick"), up = *tok.token_to_id("\xC4\xA0up");
  const int64_t eot = *tok.token_to_id("<|endoftext|>");
  EXPECT_EQ(tok.encode("pick up"), (std::vector<int64_t>{pick, up}));
  const std::vector<int64_t> ids = tok.encode("pick up<|endoftext|>x\xC3\xA9");
  ASSERT_EQ(ids.size(), 6u);  // pick, Ġup, <|endoftext|>, x, and the two bytes of é
  EXPECT_EQ(ids[2], eot);
  EXPECT_EQ(tok.decode(ids), "pick up<|endoftext|>x\xC3\xA9");
  EXPECT_EQ(tok.vocab_size(), eot + 1);
  EXPECT_FALSE(tok.bos_id());
  // A lone continuation byte decodes to U+FFFD, like String::from_utf8_lossy.
  const std::vector<int64_t> half{ids[4]};  // 0xC3 alone
  EXPECT_EQ(tok.decode(half), "\xEF\xBF\xBD");
  EXPECT_EQ(tok.asset_files(), (std::vector<std::filesystem::path>{path}));
}

TEST_F(ByteLevelBpeTest, SpecialTokensFromOptionsOrTokenizerConfig) {
  write(tiny());
  dir_.write("tokenizer_config.json",
             R"({"bos_token": {"content": "<|endoftext|>"}, "eos_token": "<|endoftext|>"})");
  const ByteLevelBpeTokenizer tok = make(dir_.path().string());  // a directory works too
  ASSERT_TRUE(tok.bos_id());
  EXPECT_EQ(tok.encode("pick", true, true),
            (std::vector<int64_t>{*tok.bos_id(), *tok.token_to_id("pick"), *tok.eos_id()}));
  EXPECT_EQ(tok.asset_files().size(), 2u);
  ByteLevelBpeOptions o;
  o.tokenizer_path = dir_.path().string();
  o.pad_token = "nope";
  FLUXVLA_EXPECT_THROW_WITH(ByteLevelBpeTokenizer{o}, ConfigError, "pad_token", "\"nope\" is not a token");
}

TEST_F(ByteLevelBpeTest, ErrorsNameTheFileAndKey) {
  FLUXVLA_EXPECT_THROW_WITH(make((dir_.path() / "missing.json").string()), IoError, "missing.json");
  const std::string corrupt = dir_.write("corrupt.json", "{\"model\": [").string();
  FLUXVLA_EXPECT_THROW_WITH(make(corrupt), FormatError, "corrupt.json", "invalid JSON");

  json j = tiny();
  j["model"].erase("vocab");
  FLUXVLA_EXPECT_THROW_WITH(make(write(j, "a.json")), FormatError, "a.json", "model.vocab", "missing");
  j = tiny();
  j["model"]["merges"].push_back("q z");
  FLUXVLA_EXPECT_THROW_WITH(make(write(j, "b.json")), FormatError, "model.merges[5]",
                            "\"qz\" is not in model.vocab");
  j = tiny();
  j["model"]["merges"][0] = 7;
  FLUXVLA_EXPECT_THROW_WITH(make(write(j, "c.json")), FormatError, "model.merges[0]");
  j = tiny();
  j["model"]["type"] = "WordPiece";
  FLUXVLA_EXPECT_THROW_WITH(make(write(j, "d.json")), FormatError, "model.type", "WordPiece");
  j = tiny();
  j["pre_tokenizer"] = {{"type", "Sequence"},
                        {"pretokenizers", json::array({{{"type", "Split"},
                                                        {"pattern", {{"Regex", "\\w+"}}},
                                                        {"behavior", "Isolated"},
                                                        {"invert", false}},
                                                       {{"type", "ByteLevel"}, {"use_regex", false}}})}};
  FLUXVLA_EXPECT_THROW_WITH(make(write(j, "e.json")), FormatError,
                            "pre_tokenizer.pretokenizers[0].pattern.Regex", "unsupported regex");
  j = tiny();
  j["normalizer"] = {{"type", "Lowercase"}};
  FLUXVLA_EXPECT_THROW_WITH(make(write(j, "f.json")), FormatError, "normalizer.type", "Lowercase");
  j = tiny();
  j["model"]["vocab"]["pi"] = -3;
  FLUXVLA_EXPECT_THROW_WITH(make(write(j, "g.json")), FormatError, "model.vocab.pi");
}

TEST_F(ByteLevelBpeTest, UnknownIdsAndBadTextThrow) {
  const ByteLevelBpeTokenizer tok = make(write(tiny()));
  const std::vector<int64_t> bad{0, tok.vocab_size()};
  FLUXVLA_EXPECT_THROW_WITH(tok.decode(bad), InvalidArgument, "unknown token id");
  const std::vector<int64_t> negative{-1};
  FLUXVLA_EXPECT_THROW_WITH(tok.decode(negative), InvalidArgument, "unknown token id -1");
  FLUXVLA_EXPECT_THROW_WITH(tok.encode("ab\xFF"), InvalidArgument, "UTF-8", "byte 2");
  FLUXVLA_EXPECT_THROW_WITH(tok.encode("x", true), InvalidArgument, "add_bos");
}

TEST_F(ByteLevelBpeTest, BuildsThroughTheRegistry) {
  Registry registry;
  register_tokenizers(registry);
  ConfigValue config = ConfigValue::map();
  config.set("type", ConfigValue::string("ByteLevelBPE"));
  config.set("tokenizer_path", ConfigValue::string(write(tiny())));
  const auto tok = registry.build<Tokenizer>(config, "data.tokenizer");
  EXPECT_EQ(tok->decode(tok->encode("pick up")), "pick up");
  config.set("bos_tokn", ConfigValue::string("x"));
  FLUXVLA_EXPECT_THROW_WITH(registry.build<Tokenizer>(config, "data.tokenizer"), ConfigError, "bos_tokn",
                            "did you mean");
}

}  // namespace
}  // namespace fluxvla::data
