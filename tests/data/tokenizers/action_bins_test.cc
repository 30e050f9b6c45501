#include "fluxvla/data/tokenizers/action_bins.h"

#include <cmath>
#include <limits>
#include <random>

#include "fluxvla/core/error.h"
#include "test_support.h"

namespace fluxvla::data {
namespace {

class ActionBinsTest : public testing::FluxvlaTest {};

constexpr int64_t kVocab = 32000;  // Llama 2

TEST_F(ActionBinsTest, OpenVlaEdgesAndIds) {
  const ActionBinTokenizer bins(ActionBinOptions{}, kVocab);
  EXPECT_EQ(bins.num_bins(), 256);
  EXPECT_EQ(bins.first_token_id(), kVocab - 256);
  EXPECT_EQ(bins.edges().size(), 256u);
  EXPECT_EQ(bins.token(-1.0), kVocab - 1);   // bin 0 -> the last id
  EXPECT_EQ(bins.token(-5.0), kVocab - 1);   // clipped
  EXPECT_EQ(bins.token(1.0), kVocab - 256);  // only x == max reaches the top bin
  EXPECT_EQ(bins.token(9.0), kVocab - 256);
  EXPECT_EQ(bins.bin(std::nextafter(1.0, 0.0)), 254);
  EXPECT_EQ(bins.bin(0.0), 127);  // 0 lies in [e_127, e_128) = [-1/255, 1/255)
  const double step = 2.0 / 255.0;
  // The top bin decodes like the last interval (OpenVLA's index clip).
  EXPECT_DOUBLE_EQ(bins.value(kVocab - 256), bins.value(kVocab - 255));
  EXPECT_NEAR(bins.value(kVocab - 1), -1.0 + step / 2, 1e-15);
  FLUXVLA_EXPECT_THROW_WITH(bins.value(kVocab - 257), InvalidArgument, "not an action token");
  FLUXVLA_EXPECT_THROW_WITH(bins.value(kVocab), InvalidArgument, "not an action token");
  FLUXVLA_EXPECT_THROW_WITH(bins.bin(std::numeric_limits<double>::quiet_NaN()), InvalidArgument,
                            "not finite");
}

TEST_F(ActionBinsTest, RoundTripErrorIsAtMostHalfABin) {
  for (ActionBinConvention c : {ActionBinConvention::kOpenVla, ActionBinConvention::kUniform}) {
    ActionBinOptions o;
    o.convention = c;
    const ActionBinTokenizer bins(o, kVocab);
    const double half = c == ActionBinConvention::kOpenVla ? 1.0 / 255.0 : 1.0 / 256.0;
    FLUXVLA_TEST_SEED_SCOPE(seed, 1234);
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<float> dist(-1.2f, 1.2f);
    std::vector<float> actions(4096);
    for (float& a : actions) a = dist(rng);
    actions[0] = -1.0f, actions[1] = 1.0f, actions[2] = 0.0f;
    const std::vector<int64_t> ids = bins.encode(actions);
    const std::vector<float> back = bins.decode(ids);
    for (size_t i = 0; i < actions.size(); ++i) {
      const double clipped = std::clamp<double>(actions[i], -1.0, 1.0);
      ASSERT_TRUE(bins.is_action_token(ids[i])) << "seed " << seed << " i " << i;
      EXPECT_LE(std::abs(back[i] - clipped), half + 1e-6) << "seed " << seed << " x " << actions[i];
    }
  }
}

TEST_F(ActionBinsTest, UniformConventionHasNEqualBins) {
  ActionBinOptions o;
  o.num_bins = 4;
  o.convention = ActionBinConvention::kUniform;
  const ActionBinTokenizer bins(o, 10);
  EXPECT_EQ(bins.edges(), (std::vector<double>{-1.0, -0.5, 0.0, 0.5, 1.0}));
  EXPECT_EQ(bins.bin(-1.0), 0);
  EXPECT_EQ(bins.bin(-0.5), 1);
  EXPECT_EQ(bins.bin(0.99), 3);
  EXPECT_EQ(bins.bin(1.0), 3);
  EXPECT_EQ(bins.token(1.0), 6);
  EXPECT_EQ(bins.value(6), 0.75);
  EXPECT_EQ(bins.value(9), -0.75);
}

TEST_F(ActionBinsTest, ValidatesOptionsAndSpans) {
  ActionBinOptions o;
  o.num_bins = 1;
  FLUXVLA_EXPECT_THROW_WITH(ActionBinTokenizer(o, 100), ConfigError, "num_bins = 1");
  o = {};
  o.min_action = 1.0;
  FLUXVLA_EXPECT_THROW_WITH(ActionBinTokenizer(o, 1000), ConfigError, "min_action");
  FLUXVLA_EXPECT_THROW_WITH(ActionBinTokenizer(ActionBinOptions{}, 100), ConfigError, "vocab_size = 100");
  const ActionBinTokenizer bins(ActionBinOptions{}, kVocab);
  std::vector<float> a{0.f, std::numeric_limits<float>::infinity()};
  FLUXVLA_EXPECT_THROW_WITH(bins.encode(a), InvalidArgument, "action[1]");
  std::vector<int64_t> ids(1);
  FLUXVLA_EXPECT_THROW_WITH(bins.encode(a, ids), InvalidArgument, "2 actions but 1");
  const std::vector<int64_t> text_ids{5};
  FLUXVLA_EXPECT_THROW_WITH(bins.decode(text_ids), InvalidArgument, "ids[0] = 5");
}

}  // namespace
}  // namespace fluxvla::data
