// `fluxvla postprocess run|profile|bench|plot`: trajectory post-processing from the command line.
//   run      process chunks from a JSON file with a configured backend (used by tests/interop)
//   profile  time-optimal jerk-limited durations for start states (compared with Ruckig)
//   bench    12-joint, 50-step tracking benchmark of both backends; JSON with latencies, and the
//            problem stream for bench/postprocess_compare.py (OSQP and Ruckig on the same inputs)
//   plot     SVG of reference vs processed position / velocity / acceleration / jerk for a sample
//            two-chunk trajectory, stitch boundary marked
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>

#include "commands.h"
#include "fluxvla/core/config_io.h"
#include "fluxvla/core/config_loader.h"
#include "fluxvla/core/error.h"
#include "fluxvla/core/registry.h"
#include "fluxvla/core/rng.h"
#include "fluxvla/core/timing.h"
#include "fluxvla/io/atomic_file_writer.h"
#include "fluxvla/runtime/postprocess/jerk_profile.h"
#include "fluxvla/runtime/postprocess/jointwise_post_processor.h"
#include "fluxvla/runtime/postprocess/post_processor.h"
#include "modules.h"
#include "svg_plot.h"

namespace fluxvla::app {
namespace {

using nlohmann::ordered_json;
using postprocess::PostProcessor;
using postprocess::PostProcessReport;
using postprocess::Trajectory;
using postprocess::TrajectoryLayout;

ordered_json read_json_file(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw IoError(fmt::format("cannot read '{}'", path));
  try {
    return ordered_json::parse(in);
  } catch (const std::exception& e) {
    throw FormatError(fmt::format("'{}': invalid JSON: {}", path, e.what()));
  }
}

// Results are written atomically (temporary name, fsync, rename): a killed run leaves the old file.
void write_text_file(const std::string& path, const std::string& text) {
  io::write_file_atomically(path, text);
}

std::vector<double> matrix_from_json(const ordered_json& m, const std::string& what, int64_t* rows,
                                     int64_t* cols) {
  if (!m.is_array() || m.empty())
    throw InvalidArgument(fmt::format("{}: expected a non-empty [H][D] array", what));
  *rows = static_cast<int64_t>(m.size());
  *cols = m[0].is_array() ? static_cast<int64_t>(m[0].size()) : 0;
  std::vector<double> out;
  for (size_t r = 0; r < m.size(); ++r) {
    if (!m[r].is_array() || static_cast<int64_t>(m[r].size()) != *cols) {
      throw InvalidArgument(fmt::format("{}[{}]: expected {} numbers", what, r, *cols));
    }
    for (const auto& x : m[r]) {
      if (x.is_number()) {
        out.push_back(x.get<double>());
      } else if (x.is_null() || (x.is_string() && x.get<std::string>() == "nan")) {
        out.push_back(std::nan(""));
      } else {
        throw InvalidArgument(fmt::format("{}[{}]: not a number", what, r));
      }
    }
  }
  return out;
}

Trajectory trajectory_from_json(const ordered_json& j, const std::string& what) {
  Trajectory t;
  if (!j.is_object()) throw InvalidArgument(what + ": expected an object");
  t.start_time_s = j.value("start_time_s", 0.0);
  if (!j.contains("period_s")) throw InvalidArgument(what + ": missing period_s");
  t.period_s = j.at("period_s").get<double>();
  t.positions = matrix_from_json(j.at("positions"), what + ".positions", &t.horizon, &t.dim);
  for (const char* key : {"velocities", "accelerations"}) {
    if (!j.contains(key) || j.at(key).is_null()) continue;
    int64_t r = 0, c = 0;
    auto values = matrix_from_json(j.at(key), what + "." + key, &r, &c);
    if (r != t.horizon || c != t.dim)
      throw InvalidArgument(fmt::format("{}.{}: shape differs from positions", what, key));
    (std::string(key) == "velocities" ? t.velocities : t.accelerations) = std::move(values);
  }
  t.check_layout(what);
  return t;
}

ordered_json matrix_to_json(const std::vector<double>& v, int64_t rows, int64_t cols) {
  ordered_json m = ordered_json::array();
  for (int64_t r = 0; r < rows; ++r) {
    ordered_json row = ordered_json::array();
    for (int64_t c = 0; c < cols; ++c) {
      const double x = v[r * cols + c];
      row.push_back(std::isfinite(x) ? ordered_json(x) : ordered_json(nullptr));
    }
    m.push_back(std::move(row));
  }
  return m;
}

ordered_json trajectory_to_json(const Trajectory& t) {
  ordered_json j;
  j["start_time_s"] = t.start_time_s;
  j["period_s"] = t.period_s;
  j["positions"] = matrix_to_json(t.positions, t.horizon, t.dim);
  if (t.has_velocities()) j["velocities"] = matrix_to_json(t.velocities, t.horizon, t.dim);
  if (t.has_accelerations()) j["accelerations"] = matrix_to_json(t.accelerations, t.horizon, t.dim);
  return j;
}

ordered_json report_to_json(const PostProcessReport& r) {
  ordered_json j;
  j["stitch"] = postprocess::to_string(r.stitch);
  j["stitch_rows"] = r.stitch_rows;
  j["num_fallbacks"] = r.num_fallbacks;
  j["settle_compression"] = r.settle_compression;
  j["settled"] = r.settled;
  j["joints"] = ordered_json::array();
  for (const auto& jr : r.joints) {
    j["joints"].push_back(
        {{"channel", jr.channel},
         {"status", postprocess::to_string(jr.status)},
         {"fallback", postprocess::to_string(jr.fallback)},
         {"iterations", jr.iterations},
         {"terminal_viability_relaxed", jr.terminal_viability_relaxed},
         {"max_limit_ratio",
          std::isfinite(jr.max_limit_ratio) ? ordered_json(jr.max_limit_ratio) : ordered_json(nullptr)}});
  }
  return j;
}

// The post-processing block of a config file: `inference.postprocess` when present, else the root.
ConfigValue load_postprocess_block(const std::string& path, const std::vector<std::string>& overrides,
                                   std::string* block_path) {
  ConfigLoadOptions options;
  options.overrides = overrides;
  ConfigValue root = load_config(path, options);
  if (const ConfigValue* inference = root.find("inference")) {
    if (const ConfigValue* block = inference->find("postprocess")) {
      *block_path = "inference.postprocess";
      return *block;
    }
  }
  *block_path = "postprocess";
  return root;
}

std::unique_ptr<PostProcessor> build_processor(const ConfigValue& block, const std::string& block_path,
                                               TrajectoryLayout layout, ConfigValue* resolved) {
  Registry registry;
  register_all_modules(&registry);
  if (resolved) *resolved = registry.resolve(PostProcessor::kRegistryCategory, block, block_path);
  return registry.build<PostProcessor>(block, block_path, layout);
}

// Synthetic policy-like references: per joint a sum of two sinusoids plus small noise, rolling
// forward `advance` steps per call (as chunks of an asynchronous runner).
struct SyntheticStream {
  int joints = 12, horizon = 50;
  double period_s = 1.0 / 30.0;
  int advance = 10;
  uint64_t seed = 7;
  std::vector<double> amp1, freq1, phase1, amp2, freq2, phase2, offset;

  void init() {
    Rng rng(seed);
    for (int j = 0; j < joints; ++j) {
      offset.push_back(rng.uniform(-1.0, 1.0));
      amp1.push_back(rng.uniform(0.2, 0.8));
      freq1.push_back(rng.uniform(0.3, 1.5));
      phase1.push_back(rng.uniform(0.0, 6.28));
      amp2.push_back(rng.uniform(0.02, 0.1));
      freq2.push_back(rng.uniform(2.0, 5.0));
      phase2.push_back(rng.uniform(0.0, 6.28));
    }
  }
  Trajectory chunk(int call, Rng* noise) const {
    Trajectory t = Trajectory::zeros(horizon, joints, call * advance * period_s, period_s, false);
    for (int r = 0; r < horizon; ++r) {
      const double time = t.time_at(r);
      for (int j = 0; j < joints; ++j) {
        t.positions[r * joints + j] = offset[j] + amp1[j] * std::sin(2 * M_PI * freq1[j] * time + phase1[j]) +
                                      amp2[j] * std::sin(2 * M_PI * freq2[j] * time + phase2[j]) +
                                      0.003 * noise->normal();
      }
    }
    return t;
  }
};

ordered_json latency_json(const LatencyRecorder& rec) {
  const LatencySummary s = rec.summary();
  return {{"count", s.count},        {"mean_ms", s.mean_s * 1e3}, {"p50_ms", s.p50_s * 1e3},
          {"p90_ms", s.p90_s * 1e3}, {"p99_ms", s.p99_s * 1e3},   {"max_ms", s.max_s * 1e3},
          {"min_ms", s.min_s * 1e3}};
}

// ---------------------------------------------------------------------------------------------

struct RunArgs {
  std::string config, input, output;
  std::vector<std::string> overrides;
};
struct ProfileArgs {
  std::string input, output;
  double dt = 0.001;
};
struct BenchArgs {
  std::string output = "postprocess_bench.json", dump_problems;
  int calls = 500, warmup = 50, threads = 1;
};
struct PlotArgs {
  std::string config, output = "postprocess.svg";
  std::vector<std::string> overrides;
  int joint = 0;
};

void cmd_run(const RunArgs& a) {
  const ordered_json request = read_json_file(a.input);
  std::string block_path;
  const ConfigValue block = load_postprocess_block(a.config, a.overrides, &block_path);
  if (!request.contains("chunks") || !request["chunks"].is_array() || request["chunks"].empty()) {
    throw InvalidArgument(a.input + ": expected {\"chunks\": [trajectory, ...]}");
  }
  const Trajectory first = trajectory_from_json(request["chunks"][0], a.input + ": chunks[0]");
  ConfigValue resolved;
  auto processor = build_processor(block, block_path, {first.horizon, first.dim}, &resolved);
  ordered_json result;
  result["config"] = to_json(resolved);
  result["outputs"] = ordered_json::array();
  Trajectory out;
  for (size_t i = 0; i < request["chunks"].size(); ++i) {
    const Trajectory chunk =
        trajectory_from_json(request["chunks"][i], fmt::format("{}: chunks[{}]", a.input, i));
    const PostProcessReport& report = processor->process(chunk, &out);
    ordered_json o = trajectory_to_json(out);
    o["report"] = report_to_json(report);
    result["outputs"].push_back(std::move(o));
  }
  write_text_file(a.output, result.dump(1) + "\n");
}

void cmd_profile(const ProfileArgs& a) {
  const ordered_json cases = read_json_file(a.input);
  if (!cases.is_array()) throw InvalidArgument(a.input + ": expected a list of cases");
  ordered_json out = ordered_json::array();
  for (size_t i = 0; i < cases.size(); ++i) {
    const auto& c = cases[i];
    const postprocess::JointState s{c.at("position").get<double>(), c.at("velocity").get<double>(),
                                    c.at("acceleration").get<double>()};
    const postprocess::KinematicLimits l{c.at("max_velocity").get<double>(),
                                         c.at("max_acceleration").get<double>(),
                                         c.at("max_jerk").get<double>()};
    const double target = c.at("target").get<double>();
    postprocess::JerkProfile profile;
    const auto status = postprocess::plan_to_rest(s, target, l, &profile);
    // Stepped arrival: advance the online generator by dt until it lands on the target.
    postprocess::JointState state = s;
    int64_t steps = 0;
    double max_ratio = 0;
    while (steps < 10000000 &&
           !(state.position == target && state.velocity == 0 && state.acceleration == 0)) {
      const double a_prev = state.acceleration;
      postprocess::step_towards(&state, target, a.dt, l);
      ++steps;
      max_ratio = std::max({max_ratio, std::fabs(state.velocity) / l.max_velocity,
                            std::fabs(state.acceleration) / l.max_acceleration,
                            std::fabs(state.acceleration - a_prev) / a.dt / l.max_jerk});
    }
    const auto end = profile.end();
    out.push_back({{"duration_s", profile.duration_s()},
                   {"status", postprocess::to_string(status)},
                   {"end_error", std::max({std::fabs(end.position - target), std::fabs(end.velocity),
                                           std::fabs(end.acceleration)})},
                   {"stepped_arrival_s", static_cast<double>(steps) * a.dt},
                   {"stepped_max_limit_ratio", max_ratio}});
  }
  write_text_file(a.output, out.dump(1) + "\n");
}

// {max_velocity, max_acceleration, max_jerk} of a joint-wise processor whose joints share one
// set of limits (throws otherwise: the reference solvers are run with one set).
ordered_json uniform_limits_json(const PostProcessor& processor, const std::string& type) {
  const auto* jointwise = dynamic_cast<const postprocess::JointwisePostProcessor*>(&processor);
  if (jointwise == nullptr || jointwise->limits().empty())
    throw Error(fmt::format("postprocess bench: {} is not a joint-wise processor", type));
  const postprocess::KinematicLimits& l = jointwise->limits().front();
  for (const auto& other : jointwise->limits()) {
    if (other.max_velocity != l.max_velocity || other.max_acceleration != l.max_acceleration ||
        other.max_jerk != l.max_jerk) {
      throw Error(
          fmt::format("postprocess bench: {} has per-joint limits; the comparison needs one set", type));
    }
  }
  return {
      {"max_velocity", l.max_velocity}, {"max_acceleration", l.max_acceleration}, {"max_jerk", l.max_jerk}};
}

void cmd_bench(const BenchArgs& a) {
  SyntheticStream stream;
  stream.init();
  const int total = a.warmup + a.calls;
  std::vector<Trajectory> chunks;
  Rng noise(stream.seed + 1);
  for (int c = 0; c < total; ++c) chunks.push_back(stream.chunk(c, &noise));
  const TrajectoryLayout layout{stream.horizon, stream.joints};
  ordered_json result;
  result["setting"] = {{"joints", stream.joints},
                       {"horizon", stream.horizon},
                       {"period_s", stream.period_s},
                       {"advance_steps", stream.advance},
                       {"calls", a.calls},
                       {"warmup_calls", a.warmup},
                       {"threads", a.threads},
                       {"mode", "tracking"},
                       {"stitch_steps", 0}};
  ordered_json problems = ordered_json::array();
  for (const std::string type : {"JointMpc", "JerkLimitedFilter"}) {
    ConfigValue block =
        parse_yaml(fmt::format("{{type: {}, mode: tracking, num_threads: {}{}}}", type, a.threads,
                               type == "JointMpc" ? fmt::format(", period_s: {}", stream.period_s) : ""));
    auto processor = build_processor(block, "postprocess", layout, nullptr);
    // The limits the processors actually enforce (their defaults), recorded for the reference
    // solvers of bench/postprocess_compare.py; both backends and every joint must agree.
    const ordered_json limits = uniform_limits_json(*processor, type);
    if (!result["setting"].contains("limits")) result["setting"]["limits"] = limits;
    if (result["setting"]["limits"] != limits) {
      throw Error(fmt::format("postprocess bench: {} enforces limits {} but the other backend {}", type,
                              limits.dump(), result["setting"]["limits"].dump()));
    }
    LatencyRecorder rec;
    rec.reserve(total);
    Trajectory out = Trajectory::zeros(layout.horizon, layout.action_dim, 0, stream.period_s, true);
    int64_t fallbacks = 0, iterations = 0, max_iterations = 0;
    double max_ratio = 0;
    for (int c = 0; c < total; ++c) {
      Stopwatch sw;
      const PostProcessReport& report = processor->process(chunks[c], &out);
      const double elapsed = sw.elapsed_s();
      if (c < a.warmup) continue;
      rec.add(elapsed);
      fallbacks += report.num_fallbacks;
      for (const auto& j : report.joints) {
        iterations += j.iterations;
        max_iterations = std::max<int64_t>(max_iterations, j.iterations);
        max_ratio = std::max(max_ratio, j.max_limit_ratio);
      }
      if (type == "JointMpc" && !a.dump_problems.empty()) {
        ordered_json p;
        p["reference"] = matrix_to_json(chunks[c].positions, layout.horizon, layout.action_dim);
        p["start_time_s"] = chunks[c].start_time_s;
        p["solution_q"] = matrix_to_json(out.positions, layout.horizon, layout.action_dim);
        problems.push_back(std::move(p));
      }
      if (type == "JerkLimitedFilter" && !a.dump_problems.empty()) {
        problems[c - a.warmup]["filter_q"] = matrix_to_json(out.positions, layout.horizon, layout.action_dim);
      }
    }
    ordered_json r = latency_json(rec);
    r["fallbacks"] = fallbacks;
    r["mean_iterations_per_joint"] =
        static_cast<double>(iterations) / (static_cast<double>(a.calls) * layout.action_dim);
    r["max_iterations_per_joint"] = max_iterations;
    r["max_limit_ratio"] = max_ratio;
    result[type == "JointMpc" ? "ours_mpc" : "ours_filter"] = r;
    std::fprintf(stderr, "%s: %s\n", type.c_str(), rec.summary().to_string().c_str());
  }
  write_text_file(a.output, result.dump(1) + "\n");
  if (!a.dump_problems.empty()) {
    ordered_json dump;
    dump["setting"] = result["setting"];
    dump["problems"] = std::move(problems);
    write_text_file(a.dump_problems, dump.dump() + "\n");
  }
}

void cmd_plot(const PlotArgs& a) {
  ConfigValue block;
  std::string block_path = "postprocess";
  if (a.config.empty()) {
    block = parse_yaml(
        "{type: JointMpc, mode: tracking, stitch_steps: 6, max_velocity: [1.5], max_acceleration: [6.0], "
        "max_jerk: [40.0]}");
    for (const std::string& o : a.overrides) apply_override(&block, o);
  } else {
    block = load_postprocess_block(a.config, a.overrides, &block_path);
  }
  SyntheticStream stream;
  stream.joints = 2;
  stream.init();
  for (double& amp : stream.amp2) amp *= 0.3;  // a policy-like reference: smooth motion plus some jitter
  const TrajectoryLayout layout{stream.horizon, stream.joints};
  ConfigValue resolved;
  auto processor = build_processor(block, block_path, layout, &resolved);
  if (a.joint < 0 || a.joint >= stream.joints)
    throw InvalidArgument(fmt::format("--joint {} out of range", a.joint));
  Rng noise(3);
  // Two chunks: the second arrives `advance` steps later while the first is executing; a jump in
  // the reference makes the boundary handling visible.
  Trajectory first = stream.chunk(0, &noise), second = stream.chunk(1, &noise);
  for (int64_t r = 0; r < second.horizon; ++r) second.positions[r * second.dim + a.joint] += 0.15;
  Trajectory out1, out2;
  processor->process(first, &out1);
  const PostProcessReport report = processor->process(second, &out2);
  const int j = a.joint;
  const double dt = stream.period_s;
  auto column = [&](const Trajectory& t, const std::vector<double>& v) {
    Series s;
    for (int64_t r = 0; r < t.horizon; ++r) {
      s.t.push_back(t.time_at(r));
      s.y.push_back(v[r * t.dim + j]);
    }
    return s;
  };
  auto derivative = [&](const Series& s) {
    Series d;
    for (size_t i = 0; i + 1 < s.t.size(); ++i) {
      d.t.push_back(s.t[i]);
      d.y.push_back((s.y[i + 1] - s.y[i]) / dt);
    }
    return d;
  };
  auto style = [](Series s, const char* color, const char* dash, const char* label, double width = 1.6) {
    s.color = color;
    s.dash = dash;
    s.label = label;
    s.width = width;
    return s;
  };
  const Series ref1 = column(first, first.positions), ref2 = column(second, second.positions);
  const Series q1 = column(out1, out1.positions), q2 = column(out2, out2.positions);
  const Series v1 = column(out1, out1.velocities), v2 = column(out2, out2.velocities);
  const Series a1 = column(out1, out1.accelerations), a2 = column(out2, out2.accelerations);
  std::vector<std::vector<Series>> panels(4);
  panels[0] = {style(ref1, "#1f77b4", "6,4", "previous reference", 1.2),
               style(q1, "#1f77b4", "", "previous processed"),
               style(ref2, "#d62728", "6,4", "current reference", 1.2),
               style(q2, "#d62728", "", "current processed")};
  panels[1] = {style(derivative(ref1), "#1f77b4", "6,4", "previous ref. (diff)", 1.0),
               style(v1, "#1f77b4", "", "previous"),
               style(derivative(ref2), "#d62728", "6,4", "current ref. (diff)", 1.0),
               style(v2, "#d62728", "", "current")};
  panels[2] = {style(derivative(derivative(ref2)), "#d62728", "6,4", "current ref. (diff)", 0.8),
               style(a1, "#1f77b4", "", "previous"), style(a2, "#d62728", "", "current")};
  panels[3] = {style(derivative(a1), "#1f77b4", "", "previous (diff of a)"),
               style(derivative(a2), "#d62728", "", "current (diff of a)")};
  const ConfigValue* mv = resolved.find("max_velocity");
  const ConfigValue* ma = resolved.find("max_acceleration");
  const ConfigValue* mj = resolved.find("max_jerk");
  auto pick = [&](const ConfigValue* v) {
    if (!v || !v->is_list() || v->size() == 0) return 0.0;
    return v->as_list()[std::min<size_t>(v->size() - 1, static_cast<size_t>(j))].as_float();
  };
  const std::vector<double> limits = {0.0, pick(mv), pick(ma), pick(mj)};
  // Panel titles carry the units (rad for revolute joints).
  const double boundary = report.stitch == postprocess::StitchOutcome::kStitched
                              ? second.time_at(report.stitch_rows - 1)
                              : std::numeric_limits<double>::quiet_NaN();
  const std::string title =
      fmt::format("{} ({} mode), joint {}: reference vs processed", resolved.find("type")->as_string(),
                  resolved.find("mode")->as_string(), j);
  const std::string footer = fmt::format(
      "period {:.4f} s, horizon {}, second chunk starts {} steps later (+0.15 offset); "
      "report: {}",
      dt, stream.horizon, stream.advance, report.summary());
  write_text_file(a.output, svg_plot(title,
                                     {"position [rad]", "velocity [rad/s]", "acceleration [rad/s^2]",
                                      "jerk [rad/s^3] (finite difference)"},
                                     panels, limits, boundary, footer));
  std::printf("wrote %s (%s)\n", a.output.c_str(), report.summary().c_str());
}

}  // namespace

void add_postprocess_command(CLI::App* app) {
  auto* pp = app->add_subcommand("postprocess", "Trajectory post-processing: run, profile, bench, plot.");
  pp->require_subcommand(1);

  auto run_args = std::make_shared<RunArgs>();
  auto* run = pp->add_subcommand(
      "run", "Process the chunks of a JSON file ({\"chunks\": [trajectory...]}) in order.");
  run->add_option("--config", run_args->config,
                  "YAML/JSON with the post-processing block (root or inference.postprocess)")
      ->required()
      ->check(CLI::ExistingFile);
  run->add_option("--input", run_args->input, "Input JSON")->required()->check(CLI::ExistingFile);
  run->add_option("--output", run_args->output, "Output JSON")->required();
  run->add_option("--set", run_args->overrides, "Override a config value (path=value), repeatable")
      ->take_all();
  run->callback([run_args] { cmd_run(*run_args); });

  auto profile_args = std::make_shared<ProfileArgs>();
  auto* profile = pp->add_subcommand(
      "profile", "Time-optimal jerk-limited durations to a target at rest for a list of start states.");
  profile
      ->add_option("--input", profile_args->input,
                   "JSON list of {position, velocity, acceleration, target, max_*}")
      ->required()
      ->check(CLI::ExistingFile);
  profile->add_option("--output", profile_args->output, "Output JSON")->required();
  profile->add_option("--dt", profile_args->dt, "Step of the online stepping check (s)")
      ->capture_default_str();
  profile->callback([profile_args] { cmd_profile(*profile_args); });

  auto bench_args = std::make_shared<BenchArgs>();
  auto* bench = pp->add_subcommand(
      "bench",
      "12-joint, 50-step tracking latency of JointMpc and JerkLimitedFilter (compare with OSQP/Ruckig via "
      "bench/postprocess_compare.py).");
  bench->add_option("--output", bench_args->output, "Result JSON")->capture_default_str();
  bench->add_option("--calls", bench_args->calls, "Timed calls per backend")->capture_default_str();
  bench->add_option("--warmup", bench_args->warmup, "Untimed warm-up calls")->capture_default_str();
  bench->add_option("--threads", bench_args->threads, "num_threads of the processors")->capture_default_str();
  bench->add_option("--dump-problems", bench_args->dump_problems,
                    "Also write the reference stream and our outputs here");
  bench->callback([bench_args] { cmd_bench(*bench_args); });

  auto plot_args = std::make_shared<PlotArgs>();
  auto* plot = pp->add_subcommand(
      "plot", "SVG of reference vs processed position/velocity/acceleration/jerk, stitch marked.");
  plot->add_option("--config", plot_args->config, "Post-processing block (default: JointMpc, stitch_steps 6)")
      ->check(CLI::ExistingFile);
  plot->add_option("--set", plot_args->overrides, "Override a config value (path=value), repeatable")
      ->take_all();
  plot->add_option("--output", plot_args->output, "Output .svg")->capture_default_str();
  plot->add_option("--joint", plot_args->joint, "Joint to plot (0 or 1)")->capture_default_str();
  plot->callback([plot_args] { cmd_plot(*plot_args); });
}

}  // namespace fluxvla::app
