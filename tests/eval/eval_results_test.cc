// Episode records, outputs, embodiment mapping and the sharded scheduler, without a policy: the
// scheduler runs a deterministic fake episode function (a function of the episode's seed).
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>

#include <nlohmann/json.hpp>

#include "fluxvla/core/config_io.h"
#include "fluxvla/core/error.h"
#include "fluxvla/eval/embodiment.h"
#include "fluxvla/eval/episode_results.h"
#include "fluxvla/eval/sharded_evaluation.h"
#include "fluxvla/io/atomic_file_writer.h"
#include "test_support.h"

namespace fluxvla::eval {
namespace {

namespace fs = std::filesystem;
using testing::TempDir;

std::vector<EpisodeSpec> plan(int64_t tasks, int64_t trials) {
  std::vector<EpisodeSpec> p;
  for (int64_t t = 0; t < tasks; ++t) {
    for (int64_t k = 0; k < trials; ++k) {
      EpisodeSpec s;
      s.index = static_cast<int64_t>(p.size()), s.task = t, s.task_name = "task" + std::to_string(t);
      s.suite = t < 2 ? "easy" : "hard", s.trial = k, s.seed = 1000000 + static_cast<uint64_t>(k);
      p.push_back(s);
    }
  }
  return p;
}

// Outcome = a function of (task, seed): what a deterministic rollout gives.
EpisodeResult fake_episode(const EpisodeSpec& s) {
  EpisodeResult r;
  r.index = s.index, r.task = s.task_name, r.suite = s.suite, r.trial = s.trial, r.seed = s.seed;
  r.steps = 10 + static_cast<int64_t>((s.seed * 7 + static_cast<uint64_t>(s.task)) % 13);
  r.success = (s.seed + static_cast<uint64_t>(s.task)) % 3 != 0;
  r.reward = r.success ? 1.0 : 0.5;
  r.failure = r.success ? "" : "horizon";
  r.state_digest = std::to_string(s.seed * 31 + static_cast<uint64_t>(s.task));
  return r;
}

std::vector<EpisodeResult> sorted(std::vector<EpisodeResult> v) {
  std::sort(v.begin(), v.end(),
            [](const EpisodeResult& a, const EpisodeResult& b) { return a.index < b.index; });
  return v;
}

TEST(WilsonInterval, MatchesTheClosedForm) {
  // Reference values from the closed form (z = 1.96): 0/10 -> upper z^2 / (n + z^2).
  auto [lo0, hi0] = wilson_interval(0, 10);
  EXPECT_DOUBLE_EQ(lo0, 0.0);
  EXPECT_NEAR(hi0, 3.8414588 / 13.8414588, 1e-6);
  auto [lo8, hi8] = wilson_interval(8, 10);
  EXPECT_NEAR(lo8, 0.49016, 1e-4);
  EXPECT_NEAR(hi8, 0.94332, 1e-4);
  auto [lo50, hi50] = wilson_interval(50, 50);
  EXPECT_NEAR(lo50, 0.928652, 1e-5);
  EXPECT_DOUBLE_EQ(hi50, 1.0);
  auto [ln, hn] = wilson_interval(0, 0);
  EXPECT_EQ(ln, 0.0);
  EXPECT_EQ(hn, 1.0);
}

TEST(EpisodeResults, RoundTripAndTruncatedLastLine) {
  TempDir tmp;
  std::string text;
  for (const EpisodeSpec& s : plan(1, 3)) text += fake_episode(s).to_json().dump() + "\n";
  const fs::path f = tmp.write("a.jsonl", text + R"({"index": 3, "task": "ta)");
  const std::vector<EpisodeResult> back = read_episode_results(f);
  ASSERT_EQ(back.size(), 3u);  // the unterminated 4th line is a worker killed mid-write
  for (size_t i = 0; i < back.size(); ++i)
    EXPECT_TRUE(back[i].same_outcome(fake_episode(plan(1, 3)[i]))) << i;

  const fs::path bad = tmp.write("b.jsonl", text + "{not json}\n");
  FLUXVLA_EXPECT_THROW_WITH(read_episode_results(bad), FormatError, "b.jsonl:4", "not JSON");
  const fs::path missing = tmp.write("c.jsonl", R"({"index": 0, "task": "t"})"
                                                "\n");
  FLUXVLA_EXPECT_THROW_WITH(read_episode_results(missing), FormatError, "c.jsonl:1", "not an episode result");
  EXPECT_TRUE(read_episode_results(tmp.path() / "absent.jsonl").empty());
}

TEST(EvalOutputs, SummaryTasksSuitesAndReport) {
  TempDir tmp;
  EvalReportInput in;
  in.evaluator = "Test";
  in.plan = plan(3, 4);
  for (const EpisodeSpec& s : in.plan) in.results.push_back(fake_episode(s));
  std::reverse(in.results.begin(), in.results.end());  // any order in, plan order out
  in.results[0].video = "videos/task2/trial_003.mp4";
  const nlohmann::ordered_json summary = write_eval_outputs(tmp.path(), in);
  int64_t ok = 0;
  for (const EpisodeResult& r : in.results) ok += r.success ? 1 : 0;
  EXPECT_EQ(summary["status"], "complete");
  EXPECT_EQ(summary["episodes"], 12);
  EXPECT_EQ(summary["successes"], ok);
  EXPECT_EQ(summary["suites"]["easy"]["episodes"], 8);
  EXPECT_EQ(summary["suites"]["hard"]["episodes"], 4);
  const auto [lo, hi] = wilson_interval(ok, 12);
  EXPECT_DOUBLE_EQ(summary["wilson95"][0].get<double>(), lo);
  EXPECT_DOUBLE_EQ(summary["wilson95"][1].get<double>(), hi);

  const std::vector<EpisodeResult> lines = read_episode_results(tmp.path() / "episodes.jsonl");
  ASSERT_EQ(lines.size(), 12u);
  for (size_t i = 0; i < lines.size(); ++i) EXPECT_EQ(lines[i].index, static_cast<int64_t>(i));
  const auto tasks = nlohmann::json::parse(io::read_whole_file(tmp.path() / "tasks.json"));
  ASSERT_EQ(tasks.size(), 3u);
  EXPECT_EQ(tasks[2]["videos"][0], "videos/task2/trial_003.mp4");
  const std::string html = io::read_whole_file(tmp.path() / "report.html");
  EXPECT_NE(html.find("<video src=\"videos/task2/trial_003.mp4\""), std::string::npos);
  EXPECT_EQ(std::count(html.begin(), html.end(), '\n') > 10, true);
  EXPECT_NE(html.find("id=\"task-bars\""), std::string::npos);
  // One bar per task.
  size_t bars = 0;
  for (size_t p = html.find("class=\"bar\""); p != std::string::npos; p = html.find("class=\"bar\"", p + 1))
    ++bars;
  EXPECT_EQ(bars, 3u);
}

TEST(EvalOutputs, CrashedWorkersMakeTheSummaryIncomplete) {
  TempDir tmp;
  EvalReportInput in;
  in.plan = plan(1, 4);
  in.results = {fake_episode(in.plan[0]), fake_episode(in.plan[2])};
  WorkerFailure f;
  f.worker = 1, f.status = "killed by signal 6 (Aborted)", f.log = tmp.path() / "workers" / "worker-1.log";
  f.unfinished = {in.plan[1], in.plan[3]};
  in.failures = {f};
  const auto summary = write_eval_outputs(tmp.path(), in);
  EXPECT_EQ(summary["status"], "incomplete");
  EXPECT_EQ(summary["unfinished_episodes"], 2);
  EXPECT_EQ(summary["episodes"], 2);
  EXPECT_EQ(summary["crashed"][0]["unfinished"][1]["trial"], 3);
  EXPECT_EQ(summary["crashed"][0]["log"], "workers/worker-1.log");
  EXPECT_NE(io::read_whole_file(tmp.path() / "report.html").find("id=\"incomplete\""), std::string::npos);
}

TEST(ShardedEvaluation, ResultsAreTheSameForAnyWorkerCountAndSharding) {
  const std::vector<EpisodeSpec> p = plan(3, 5);
  std::vector<std::vector<EpisodeResult>> runs;
  for (auto [workers, by] : std::vector<std::pair<int64_t, ShardBy>>{
           {1, ShardBy::kEpisode}, {2, ShardBy::kEpisode}, {3, ShardBy::kTask}, {4, ShardBy::kEpisode}}) {
    TempDir tmp;
    ShardOptions o;
    o.workers = workers, o.by = by, o.progress = false, o.total = static_cast<int64_t>(p.size());
    const ShardOutcome out = run_sharded(p, o, tmp.path(), [](int64_t) { return EpisodeFn(fake_episode); });
    EXPECT_TRUE(out.failures.empty()) << workers;
    runs.push_back(sorted(out.results));
    ASSERT_EQ(runs.back().size(), p.size()) << workers;
    if (by == ShardBy::kTask) {
      for (const EpisodeResult& r : runs.back())
        EXPECT_EQ(r.worker, std::stoi(r.task.substr(4)) % 3) << r.index;
    } else if (workers > 1) {
      for (const EpisodeResult& r : runs.back()) EXPECT_EQ(r.worker, r.index % workers) << r.index;
    }
  }
  for (size_t k = 1; k < runs.size(); ++k)
    for (size_t i = 0; i < p.size(); ++i) EXPECT_TRUE(runs[k][i].same_outcome(runs[0][i])) << k << " " << i;
}

TEST(ShardedEvaluation, ACrashedWorkerIsReportedWithItsEpisodes) {
  const std::vector<EpisodeSpec> p = plan(1, 6);
  TempDir tmp;
  ShardOptions o;
  o.workers = 2, o.progress = false, o.total = 6;
  ::setenv("FLUXVLA_EVAL_FAULT", "abort:3", 1);
  const ShardOutcome out = run_sharded(p, o, tmp.path(), [](int64_t) { return EpisodeFn(fake_episode); });
  ::unsetenv("FLUXVLA_EVAL_FAULT");
  // Worker 1 owns 1, 3, 5: it finished 1 and aborted before 3.
  ASSERT_EQ(out.failures.size(), 1u);
  const WorkerFailure& f = out.failures[0];
  EXPECT_EQ(f.worker, 1);
  EXPECT_NE(f.status.find("signal 6"), std::string::npos) << f.status;
  ASSERT_EQ(f.unfinished.size(), 2u);
  EXPECT_EQ(f.unfinished[0].index, 3);
  EXPECT_EQ(f.unfinished[1].index, 5);
  EXPECT_NE(f.error.find("aborting before episode 3"), std::string::npos) << f.error;
  EXPECT_EQ(out.results.size(), 4u);  // 0, 2, 4 from worker 0 and 1 from worker 1
}

TEST(ShardedEvaluation, AnExceptionInAWorkerIsReportedWithItsMessage) {
  const std::vector<EpisodeSpec> p = plan(1, 4);
  TempDir tmp;
  ShardOptions o;
  o.workers = 2, o.progress = false, o.total = 4;
  const ShardOutcome out = run_sharded(p, o, tmp.path(), [](int64_t worker) -> EpisodeFn {
    if (worker == 0) throw ConfigError("policy camera 'wrist' missing");
    return fake_episode;
  });
  ASSERT_EQ(out.failures.size(), 1u);
  EXPECT_EQ(out.failures[0].status, "exit status 1");
  EXPECT_NE(out.failures[0].error.find("policy camera 'wrist' missing"), std::string::npos);
  EXPECT_EQ(out.failures[0].unfinished.size(), 2u);
  EXPECT_EQ(out.results.size(), 2u);
}

ConfigValue yaml(const std::string& text) { return parse_yaml(text, "test"); }

TEST(Embodiment, Gr1FromItsAlphabeticalRawLayout) {
  const EmbodimentLayout raw = parse_embodiment_layout(ConfigValue::string("gr1:alphabetical"), "env");
  const EmbodimentLayout model = parse_embodiment_layout(ConfigValue::string("gr1"), "policy");
  EXPECT_EQ(raw.describe(), "left_arm 7, left_hand 6, right_arm 7, right_hand 6, waist 3");
  EXPECT_EQ(model.dim(), 29);
  const EmbodimentMap to_model(raw, model, "state");
  // Raw value = 100 * part number (alphabetical) + index within the part.
  std::vector<float> in, out(29);
  const std::vector<std::pair<int, int>> alpha = {{1, 7}, {2, 6}, {3, 7}, {4, 6}, {5, 3}};
  for (auto [part, dim] : alpha)
    for (int k = 0; k < dim; ++k) in.push_back(static_cast<float>(100 * part + k));
  to_model.apply(std::span<const float>(in), std::span<float>(out));
  // Model order: left_arm (1), right_arm (3), left_hand (2), right_hand (4), waist (5).
  std::vector<float> want;
  for (auto [part, dim] : std::vector<std::pair<int, int>>{{1, 7}, {3, 7}, {2, 6}, {4, 6}, {5, 3}})
    for (int k = 0; k < dim; ++k) want.push_back(static_cast<float>(100 * part + k));
  EXPECT_EQ(out, want);
  // And back.
  const EmbodimentMap to_raw(model, raw, "action");
  std::vector<float> round(29);
  to_raw.apply(std::span<const float>(out), std::span<float>(round));
  EXPECT_EQ(round, in);
}

TEST(Embodiment, ErrorsNameThePart) {
  FLUXVLA_EXPECT_THROW_WITH(parse_embodiment_layout(ConfigValue::string("gr2"), "eval.embodiment.env"),
                            ConfigError, "eval.embodiment.env", "unknown embodiment convention 'gr2'",
                            "did you mean 'gr1'");
  const EmbodimentLayout model = parse_embodiment_layout(ConfigValue::string("gr1"), "p");
  const EmbodimentLayout no_waist =
      parse_embodiment_layout(yaml("[{left_arm: 7}, {right_arm: 7}, {left_hand: 6}, {right_hand: 6}]"), "e");
  FLUXVLA_EXPECT_THROW_WITH(EmbodimentMap(no_waist, model, "state"), ConfigError, "part 'waist'", "missing");
  const EmbodimentLayout short_hand = parse_embodiment_layout(
      yaml("[{left_arm: 7}, {right_arm: 7}, {left_hand: 5}, {right_hand: 6}, {waist: 3}]"), "e");
  FLUXVLA_EXPECT_THROW_WITH(EmbodimentMap(short_hand, model, "state"), ConfigError, "part 'left_hand'",
                            "5 values in the source layout but 6");
  FLUXVLA_EXPECT_THROW_WITH(parse_embodiment_layout(yaml("[{a: 2}, {a: 3}]"), "e"), ConfigError, "e[1]",
                            "'a' is listed twice");
  FLUXVLA_EXPECT_THROW_WITH(parse_embodiment_layout(yaml("[{a: 0}]"), "e"), ConfigError, "e[0]",
                            "dimension 0");
  FLUXVLA_EXPECT_THROW_WITH(parse_embodiment_layout(ConfigValue::string("gr1:by_size"), "e"), ConfigError,
                            "unknown part order 'by_size'");
  const EmbodimentMap m(model, model, "x");
  std::vector<float> in(28), out(29);
  FLUXVLA_EXPECT_THROW_WITH(m.apply(std::span<const float>(in), std::span<float>(out)), InvalidArgument,
                            "29 -> 29 values expected, got 28 -> 29");
}

}  // namespace
}  // namespace fluxvla::eval
