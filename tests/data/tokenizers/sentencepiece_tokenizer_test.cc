#include "fluxvla/data/tokenizers/sentencepiece_tokenizer.h"

#include <sentencepiece_trainer.h>

#include <fstream>

#include "fluxvla/core/error.h"
#include "test_support.h"

namespace fluxvla::data {
namespace {

class SentencePieceTest : public testing::FluxvlaTest {
 protected:
  static SentencePieceTokenizer make(const std::string& path) {
    SentencePieceOptions o;
    o.model_path = path;
    return SentencePieceTokenizer(o);
  }
  testing::TempDir dir_;
};

TEST_F(SentencePieceTest, MissingAndCorruptFilesNameTheFile) {
  FLUXVLA_EXPECT_THROW_WITH(make((dir_.path() / "nope.model").string()), IoError, "nope.model");
  const std::string junk = dir_.write("junk.model", "this is not a protobuf \x01\x02\x03").string();
  FLUXVLA_EXPECT_THROW_WITH(make(junk), FormatError, "junk.model", "not a valid SentencePiece model");
}

TEST_F(SentencePieceTest, TrainedModelRoundTripsWithSpecialsOnlyWhenAsked) {
  std::string corpus;
  const char* words[] = {"pick", "up", "the", "red", "cube", "place", "it", "in", "box", "open", "drawer"};
  for (int i = 0; i < 400; ++i) {
    corpus += std::string(words[i % 11]) + " " + words[(i * 7) % 11] + " " + words[(i * 3 + 1) % 11] + "\n";
  }
  const std::string input = dir_.write("corpus.txt", corpus).string();
  const std::string prefix = (dir_.path() / "sp").string();
  const auto status = sentencepiece::SentencePieceTrainer::Train(
      "--input=" + input + " --model_prefix=" + prefix +
      " --vocab_size=30 --model_type=unigram --minloglevel=2 --bos_id=1 --eos_id=2 --unk_id=0 --pad_id=3");
  ASSERT_TRUE(status.ok()) << status.ToString();
  const SentencePieceTokenizer tok = make(prefix + ".model");
  EXPECT_EQ(tok.vocab_size(), 30);
  EXPECT_EQ(tok.bos_id(), 1);
  EXPECT_EQ(tok.eos_id(), 2);
  EXPECT_EQ(tok.pad_id(), 3);
  const std::vector<int64_t> ids = tok.encode("pick up the red cube");
  ASSERT_FALSE(ids.empty());
  EXPECT_NE(ids.front(), 1);
  EXPECT_EQ(tok.decode(ids), "pick up the red cube");
  const std::vector<int64_t> with = tok.encode("pick up the red cube", true, true);
  EXPECT_EQ(with.front(), 1);
  EXPECT_EQ(with.back(), 2);
  EXPECT_EQ(with.size(), ids.size() + 2);
  EXPECT_EQ(tok.decode(with), "pick up the red cube");  // control tokens decode to nothing
  const std::vector<int64_t> bad{5, 30};
  FLUXVLA_EXPECT_THROW_WITH(tok.decode(bad), InvalidArgument, "unknown token id 30");
  EXPECT_EQ(tok.asset_files(), (std::vector<std::filesystem::path>{prefix + ".model"}));
}

TEST_F(SentencePieceTest, ModelWithoutBosRejectsAddBos) {
  const std::string input = dir_.write("c.txt", std::string(200, 'a') + "\nabc abd abe\n").string();
  const std::string prefix = (dir_.path() / "nobos").string();
  const auto status = sentencepiece::SentencePieceTrainer::Train(
      "--input=" + input + " --model_prefix=" + prefix +
      " --vocab_size=12 --model_type=bpe --minloglevel=2 --bos_id=-1 --eos_id=-1");
  ASSERT_TRUE(status.ok()) << status.ToString();
  const SentencePieceTokenizer tok = make(prefix + ".model");
  EXPECT_FALSE(tok.bos_id());
  EXPECT_FALSE(tok.eos_id());
  FLUXVLA_EXPECT_THROW_WITH(tok.encode("abc", true), InvalidArgument, "add_bos", "no BOS");
}

}  // namespace
}  // namespace fluxvla::data
