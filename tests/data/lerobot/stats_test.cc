#include "fluxvla/data/lerobot/stats.h"

#include <cmath>

#include "fluxvla/core/error.h"
#include "test_support.h"

namespace fluxvla::data::lerobot {
namespace {

class LeRobotStatsTest : public testing::FluxvlaTest {};

FeatureStats stats_of(const std::vector<double>& x) {
  double mean = 0, var = 0;
  for (double v : x) mean += v / x.size();
  for (double v : x) var += (v - mean) * (v - mean) / x.size();
  FeatureStats f;
  f.shape = {1};
  f.values = {{"mean", {mean}},
              {"std", {std::sqrt(var)}},
              {"min", {*std::min_element(x.begin(), x.end())}},
              {"max", {*std::max_element(x.begin(), x.end())}},
              {"count", {static_cast<double>(x.size())}}};
  return f;
}

TEST_F(LeRobotStatsTest, PooledAggregationEqualsStatisticsOfTheConcatenation) {
  const std::vector<double> a = {1, 2, 3, 4}, b = {10, 20}, all = {1, 2, 3, 4, 10, 20};
  const DatasetStats agg = aggregate_stats({{{"x", stats_of(a)}}, {{"x", stats_of(b)}}});
  const FeatureStats expected = stats_of(all);
  for (const char* s : {"mean", "std", "min", "max", "count"}) {
    EXPECT_NEAR(agg.at("x").get(s)[0], expected.get(s)[0], 1e-12) << s;
  }
  FLUXVLA_EXPECT_THROW_WITH(agg.at("x").get("q01"), FormatError, "no statistic 'q01'",
                            "present: count, max, mean");
}

TEST_F(LeRobotStatsTest, MismatchedSizesAreErrors) {
  FeatureStats wide = stats_of({1, 2});
  wide.values["mean"] = {1, 2};
  FLUXVLA_EXPECT_THROW_WITH(aggregate_stats({{{"x", stats_of({1, 2})}}, {{"x", wide}}}), FormatError,
                            "feature 'x'", "'mean' has 2 values");
}

}  // namespace
}  // namespace fluxvla::data::lerobot
