#include "fluxvla/eval/episode_results.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/core/logging.h"
#include "fluxvla/io/atomic_file_writer.h"

namespace fluxvla::eval {

namespace fs = std::filesystem;
using ojson = nlohmann::ordered_json;

ojson EpisodeResult::to_json() const {
  return {{"index", index},
          {"task", task},
          {"suite", suite},
          {"trial", trial},
          {"seed", seed},
          {"steps", steps},
          {"success", success},
          {"reward", reward},
          {"duration_s", duration_s},
          {"chunks", chunks},
          {"holds", holds},
          {"stale_rows", stale_rows},
          {"boundary_delta", boundary_delta},
          {"interior_delta", interior_delta},
          {"boundary_jerk", boundary_jerk},
          {"interior_jerk", interior_jerk},
          {"failure", failure},
          {"instruction", instruction},
          {"video", video},
          {"state_digest", state_digest},
          {"worker", worker}};
}

EpisodeResult EpisodeResult::from_json(const nlohmann::json& j, const std::string& where) {
  EpisodeResult r;
  try {
    r.index = j.at("index").get<int64_t>();
    r.task = j.at("task").get<std::string>();
    r.suite = j.value("suite", std::string());
    r.trial = j.at("trial").get<int64_t>();
    r.seed = j.at("seed").get<uint64_t>();
    r.steps = j.at("steps").get<int64_t>();
    r.success = j.at("success").get<bool>();
    r.reward = j.at("reward").get<double>();
    r.duration_s = j.value("duration_s", 0.0);
    r.chunks = j.value("chunks", int64_t{0});
    r.holds = j.value("holds", int64_t{0});
    r.stale_rows = j.value("stale_rows", int64_t{0});
    r.boundary_delta = j.value("boundary_delta", 0.0);
    r.interior_delta = j.value("interior_delta", 0.0);
    r.boundary_jerk = j.value("boundary_jerk", 0.0);
    r.interior_jerk = j.value("interior_jerk", 0.0);
    r.failure = j.value("failure", std::string());
    r.instruction = j.value("instruction", std::string());
    r.video = j.value("video", std::string());
    r.state_digest = j.value("state_digest", std::string());
    r.worker = j.value("worker", int64_t{0});
  } catch (const nlohmann::json::exception& e) {
    throw FormatError(fmt::format("{}: not an episode result ({})", where, e.what()));
  }
  return r;
}

bool EpisodeResult::same_outcome(const EpisodeResult& o) const {
  return index == o.index && task == o.task && trial == o.trial && seed == o.seed && steps == o.steps &&
         success == o.success && reward == o.reward && chunks == o.chunks && holds == o.holds &&
         stale_rows == o.stale_rows && failure == o.failure && instruction == o.instruction &&
         state_digest == o.state_digest;
}

std::pair<double, double> wilson_interval(int64_t successes, int64_t n, double z) {
  if (n <= 0) return {0.0, 1.0};
  const double nn = static_cast<double>(n), p = static_cast<double>(successes) / nn, z2 = z * z;
  const double denom = 1 + z2 / nn;
  const double center = (p + z2 / (2 * nn)) / denom;
  const double half = z * std::sqrt(p * (1 - p) / nn + z2 / (4 * nn * nn)) / denom;
  return {std::max(0.0, center - half), std::min(1.0, center + half)};
}

std::vector<EpisodeResult> read_episode_results(const fs::path& path) {
  std::vector<EpisodeResult> out;
  std::ifstream in(path, std::ios::binary);
  if (!in) return out;
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  size_t begin = 0;
  int64_t line = 0;
  while (begin < text.size()) {
    ++line;
    const size_t end = text.find('\n', begin);
    const std::string where = fmt::format("{}:{}", path.string(), line);
    if (end == std::string::npos) {
      log_warn("{}: skipping an unterminated last line (a worker stopped while writing it)", where);
      break;
    }
    const std::string_view row(text.data() + begin, end - begin);
    begin = end + 1;
    if (row.empty()) continue;
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(row);
    } catch (const nlohmann::json::exception& e) {
      throw FormatError(fmt::format("{}: not JSON ({})", where, e.what()));
    }
    out.push_back(EpisodeResult::from_json(j, where));
  }
  return out;
}

namespace {

struct Tally {
  int64_t n = 0, successes = 0, steps = 0, success_steps = 0, holds = 0;
  double reward = 0, boundary_delta = 0, interior_delta = 0, boundary_jerk = 0, interior_jerk = 0;
  void add(const EpisodeResult& r) {
    ++n, successes += r.success ? 1 : 0, steps += r.steps, reward += r.reward;
    success_steps += r.success ? r.steps : 0;
    holds += r.holds;
    boundary_delta += r.boundary_delta, interior_delta += r.interior_delta;
    boundary_jerk += r.boundary_jerk, interior_jerk += r.interior_jerk;
  }
  ojson to_json() const {
    const auto [lo, hi] = wilson_interval(successes, n);
    const auto mean = [&](double sum, int64_t count) {
      return count > 0 ? sum / static_cast<double>(count) : 0.0;
    };
    return {{"episodes", n},
            {"successes", successes},
            {"success_rate", mean(static_cast<double>(successes), n)},
            {"wilson95", {lo, hi}},
            {"mean_steps", mean(static_cast<double>(steps), n)},
            {"mean_steps_to_success", mean(static_cast<double>(success_steps), successes)},
            {"mean_reward", mean(reward, n)},
            {"mean_holds", mean(static_cast<double>(holds), n)},
            {"boundary_delta", mean(boundary_delta, n)},
            {"interior_delta", mean(interior_delta, n)},
            {"boundary_jerk", mean(boundary_jerk, n)},
            {"interior_jerk", mean(interior_jerk, n)}};
  }
};

std::string html_escape(std::string_view s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      default: out += c;
    }
  }
  return out;
}

// Horizontal bars (success rate) with Wilson 95% whiskers, one row per task.
std::string task_bars_svg(const ojson& tasks) {
  const int row = 26, left = 190, width = 420, top = 24;
  const int height = top + row * static_cast<int>(tasks.size()) + 30;
  std::string s = fmt::format(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" id=\"task-bars\" width=\"{}\" height=\"{}\" "
      "font-family=\"sans-serif\" font-size=\"12\">\n",
      left + width + 70, height);
  for (int k = 0; k <= 4; ++k) {
    const double x = left + width * k / 4.0;
    s += fmt::format(
        "<line x1=\"{:.1f}\" y1=\"{}\" x2=\"{:.1f}\" y2=\"{}\" stroke=\"#ddd\"/><text x=\"{:.1f}\" y=\"{}\" "
        "text-anchor=\"middle\" fill=\"#555\">{}%</text>\n",
        x, top - 6, x, height - 24, x, height - 10, k * 25);
  }
  int i = 0;
  for (const auto& t : tasks) {
    const double rate = t["success_rate"].get<double>();
    const double lo = t["wilson95"][0].get<double>(), hi = t["wilson95"][1].get<double>();
    const int y = top + row * i++;
    s += fmt::format("<text x=\"{}\" y=\"{}\" text-anchor=\"end\">{}</text>\n", left - 8, y + 16,
                     html_escape(t["task"].get<std::string>()));
    s += fmt::format(
        "<rect class=\"bar\" x=\"{}\" y=\"{}\" width=\"{:.1f}\" height=\"18\" fill=\"#4a7bd0\"/>\n", left,
        y + 3, width * rate);
    s += fmt::format(
        "<line x1=\"{0:.1f}\" y1=\"{1}\" x2=\"{2:.1f}\" y2=\"{1}\" stroke=\"#222\" stroke-width=\"1.5\"/>"
        "<line x1=\"{0:.1f}\" y1=\"{3}\" x2=\"{0:.1f}\" y2=\"{4}\" stroke=\"#222\"/>"
        "<line x1=\"{2:.1f}\" y1=\"{3}\" x2=\"{2:.1f}\" y2=\"{4}\" stroke=\"#222\"/>\n",
        left + width * lo, y + 12, left + width * hi, y + 7, y + 17);
    s += fmt::format("<text x=\"{}\" y=\"{}\">{}/{}</text>\n", left + width + 8, y + 16,
                     t["successes"].get<int64_t>(), t["episodes"].get<int64_t>());
  }
  s += "</svg>\n";
  return s;
}

}  // namespace

std::string eval_report_html(const ojson& summary, const ojson& tasks,
                             const std::vector<EpisodeResult>& results) {
  std::string h =
      "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>FluxVLA closed-loop evaluation</title>\n"
      "<style>body{font-family:sans-serif;margin:24px;color:#222}table{border-collapse:collapse}"
      "td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}th{background:#f3f3f3}"
      "td.l,th.l{text-align:left}.ok{color:#1a7f37}.bad{color:#b42318}figure{display:inline-block;"
      "margin:6px}figcaption{font-size:12px}.warn{background:#fff3cd;padding:8px}</style></head><body>\n";
  const auto [lo, hi] = std::pair{summary["wilson95"][0].get<double>(), summary["wilson95"][1].get<double>()};
  h += fmt::format("<h1>Closed-loop evaluation: {:.1f}% success</h1>\n",
                   100 * summary["success_rate"].get<double>());
  h += fmt::format(
      "<p id=\"overall\">{} of {} episodes succeeded (Wilson 95% interval {:.1f}-{:.1f}%), {} tasks, "
      "{} worker(s), {:.1f} s. Artifact <code>{}</code>, checkpoint <code>{}</code>.</p>\n",
      summary["successes"].get<int64_t>(), summary["episodes"].get<int64_t>(), 100 * lo, 100 * hi,
      tasks.size(), summary["workers"].get<int64_t>(), summary["seconds"].get<double>(),
      html_escape(summary.value("artifact", "")), html_escape(summary.value("checkpoint", "")));
  if (summary["status"] != "complete") {
    h += "<p class=\"warn\" id=\"incomplete\">Incomplete: " +
         html_escape(fmt::format("{} episode(s) never finished because a worker crashed; see summary.json "
                                 "`crashed` and rerun with --resume.",
                                 summary["unfinished_episodes"].get<int64_t>())) +
         "</p>\n";
  }
  h += "<h2>Per task</h2>\n" + task_bars_svg(tasks);
  h += "<table><tr><th class=\"l\">task</th><th class=\"l\">suite</th><th>success</th><th>95% interval</th>"
       "<th>mean steps</th><th>mean reward</th></tr>\n";
  for (const auto& t : tasks) {
    h += fmt::format(
        "<tr><td class=\"l\">{}</td><td class=\"l\">{}</td><td>{}/{} ({:.0f}%)</td><td>{:.0f}-{:.0f}%</td>"
        "<td>{:.1f}</td><td>{:.2f}</td></tr>\n",
        html_escape(t["task"].get<std::string>()), html_escape(t["suite"].get<std::string>()),
        t["successes"].get<int64_t>(), t["episodes"].get<int64_t>(), 100 * t["success_rate"].get<double>(),
        100 * t["wilson95"][0].get<double>(), 100 * t["wilson95"][1].get<double>(),
        t["mean_steps"].get<double>(), t["mean_reward"].get<double>());
  }
  h += "</table>\n";
  bool any_video = false;
  for (const EpisodeResult& r : results) any_video = any_video || !r.video.empty();
  if (any_video) {
    h += "<h2>Rollouts</h2>\n";
    for (const EpisodeResult& r : results) {
      if (r.video.empty()) continue;
      h += fmt::format(
          "<figure><video src=\"{}\" width=\"224\" controls muted loop autoplay playsinline></video>"
          "<figcaption>{} trial {} (seed {}): <span class=\"{}\">{}</span> in {} "
          "steps</figcaption></figure>\n",
          html_escape(r.video), html_escape(r.task), r.trial, r.seed, r.success ? "ok" : "bad",
          r.success ? "success" : html_escape(r.failure), r.steps);
    }
  }
  h += "<h2>Episodes</h2>\n<table><tr><th class=\"l\">task</th><th>trial</th><th>seed</th><th>steps</th>"
       "<th class=\"l\">outcome</th><th>reward</th><th>s</th></tr>\n";
  for (const EpisodeResult& r : results) {
    h += fmt::format(
        "<tr><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{}</td><td class=\"l "
        "{}\">{}</td><td>{:.2f}</td>"
        "<td>{:.2f}</td></tr>\n",
        html_escape(r.task), r.trial, r.seed, r.steps, r.success ? "ok" : "bad",
        r.success ? "success" : html_escape(r.failure), r.reward, r.duration_s);
  }
  h += "</table>\n</body></html>\n";
  return h;
}

ojson write_eval_outputs(const fs::path& out_dir, const EvalReportInput& in) {
  std::vector<EpisodeResult> results = in.results;
  std::sort(results.begin(), results.end(),
            [](const EpisodeResult& a, const EpisodeResult& b) { return a.index < b.index; });
  std::string lines;
  for (const EpisodeResult& r : results) lines += r.to_json().dump() + "\n";

  // Per task in plan order, per suite, overall.
  std::vector<std::string> task_order, suite_order;
  std::map<std::string, std::string> suite_of;
  for (const EpisodeSpec& e : in.plan) {
    if (!suite_of.count(e.task_name)) task_order.push_back(e.task_name), suite_of[e.task_name] = e.suite;
    if (std::find(suite_order.begin(), suite_order.end(), e.suite) == suite_order.end())
      suite_order.push_back(e.suite);
  }
  std::map<std::string, Tally> per_task, per_suite;
  std::map<std::string, std::vector<std::string>> videos;
  Tally all;
  for (const EpisodeResult& r : results) {
    per_task[r.task].add(r), per_suite[r.suite].add(r), all.add(r);
    if (!r.video.empty()) videos[r.task].push_back(r.video);
  }
  ojson tasks = ojson::array();
  for (const std::string& t : task_order) {
    ojson j = {{"task", t}, {"suite", suite_of[t]}};
    j.update(per_task[t].to_json());
    j["videos"] = videos[t];
    tasks.push_back(std::move(j));
  }
  ojson suites = ojson::object();
  for (const std::string& s : suite_order) suites[s] = per_suite[s].to_json();

  ojson summary = {{"evaluator", in.evaluator}};
  if (in.header.is_object()) summary.update(in.header);
  int64_t unfinished = 0;
  ojson crashed = ojson::array();
  for (const WorkerFailure& f : in.failures) {
    ojson eps = ojson::array();
    for (const EpisodeSpec& e : f.unfinished)
      eps.push_back({{"task", e.task_name}, {"trial", e.trial}, {"seed", e.seed}});
    unfinished += static_cast<int64_t>(f.unfinished.size());
    crashed.push_back({{"worker", f.worker},
                       {"status", f.status},
                       {"log", f.log.lexically_relative(out_dir).string()},
                       {"error", f.error},
                       {"unfinished", std::move(eps)}});
  }
  summary["status"] = in.failures.empty() && unfinished == 0 ? "complete" : "incomplete";
  summary["planned_episodes"] = in.plan.size();
  summary["unfinished_episodes"] = unfinished;
  summary.update(all.to_json());
  summary["suites"] = suites;
  summary["workers"] = in.workers;
  summary["seconds"] = in.seconds;
  if (!crashed.empty()) summary["crashed"] = crashed;

  fs::create_directories(out_dir);
  io::write_file_atomically(out_dir / "episodes.jsonl", lines);
  io::write_file_atomically(out_dir / "tasks.json", tasks.dump(2) + "\n");
  io::write_file_atomically(out_dir / "report.html", eval_report_html(summary, tasks, results));
  io::write_file_atomically(out_dir / "summary.json", summary.dump(2) + "\n");
  return summary;
}

}  // namespace fluxvla::eval
