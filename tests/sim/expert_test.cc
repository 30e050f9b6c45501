// Every shipped task's scripted expert on its 50 evaluation initial states (state only): the bar
// is 95% for the single-arm tasks and 90% for gym-aloha's bimanual scenes (issue 14). The full
// per-task rates over 100+ seeds are in docs/sim.md (`fluxvla sim expert TASK --episodes 100`).
#include "sim_test_util.h"

namespace fluxvla::sim {
namespace {

class ExpertTest : public fluxvla::testing::FluxvlaTest, public ::testing::WithParamInterface<std::string> {};

TEST_P(ExpertTest, SolvesItsEvaluationStates) {
  const auto task = testing::shipped(GetParam());
  auto env = task->make_env(testing::no_cameras());
  int ok = 0;
  std::string failures;
  for (int i = 0; i < 50; ++i) {
    const EpisodeRecording rec = record_episode(env.get(), kEvalSeedBase + static_cast<uint64_t>(i), {}, 4);
    ok += rec.success;
    if (!rec.success) failures += " " + std::to_string(kEvalSeedBase + i) + " (" + rec.failure + ")";
  }
  const double bar = task->info().suite == "bimanual" ? 0.90 : 0.95;
  EXPECT_GE(ok, static_cast<int>(std::ceil(bar * 50)))
      << GetParam() << ": " << ok << "/50; failed:" << failures;
}

INSTANTIATE_TEST_SUITE_P(ShippedTasks, ExpertTest, ::testing::ValuesIn(testing::shipped_task_names()),
                         [](const ::testing::TestParamInfo<std::string>& i) { return i.param; });

}  // namespace
}  // namespace fluxvla::sim
