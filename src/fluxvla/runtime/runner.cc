#include "fluxvla/runtime/runner.h"

#include <pthread.h>
#include <sched.h>
#include <time.h>

#include <cerrno>
#include <cstring>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <condition_variable>
#include <mutex>
#include <optional>
#include <thread>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/core/logging.h"
#include "fluxvla/core/rng.h"

namespace fluxvla::runtime {

namespace {
constexpr double kSensorStartTimeout = 5.0;
}

void sleep_until_monotonic(double t) {
  timespec ts;
  ts.tv_sec = static_cast<time_t>(std::floor(t));
  ts.tv_nsec = static_cast<long>((t - std::floor(t)) * 1e9);
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

void RunnerOptions::validate() const {
  if (execute_steps < 0) throw ConfigError(fmt::format("execute_steps: must be >= 0, got {}", execute_steps));
  if (!(control_hz >= 0)) throw ConfigError(fmt::format("control_hz: must be >= 0, got {}", control_hz));
  if (!(duration_s >= 0)) throw ConfigError(fmt::format("duration_s: must be >= 0, got {}", duration_s));
  if (episodes < 0) throw ConfigError(fmt::format("episodes: must be >= 0, got {}", episodes));
  if (realtime_priority < 0 || realtime_priority > 99)
    throw ConfigError(fmt::format("realtime_priority: must be in [0, 99], got {}", realtime_priority));
  if (!(spin_s >= 0 && spin_s < 0.01))
    throw ConfigError(fmt::format("spin_s: must be in [0, 0.01), got {}", spin_s));
  if (duration_s == 0 && episodes == 0)
    throw ConfigError("duration_s: 0 needs episodes > 0 (the run would not end)");
  try {
    rtc.validate();
  } catch (const ConfigError& e) {
    throw ConfigError(fmt::format("rtc.{}", e.what()));
  }
}

void StageProfile::reserve(size_t ticks, size_t chunks) {
  for (LatencyRecorder* r : {&observe, &execute, &tick_jitter, &tick_period}) r->reserve(ticks);
  for (LatencyRecorder* r : {&preprocess, &predict, &denormalize, &transport, &postprocess, &delay})
    r->reserve(chunks);
}

nlohmann::ordered_json StageProfile::to_json() const {
  nlohmann::ordered_json j;
  const auto add = [&](const char* name, const LatencyRecorder& r) {
    const LatencySummary s = r.summary();
    j[name] = {{"count", s.count},
               {"mean_ms", s.mean_s * 1e3},
               {"p50_ms", s.p50_s * 1e3},
               {"p99_ms", s.p99_s * 1e3},
               {"max_ms", s.max_s * 1e3}};
  };
  add("observe", observe);
  add("preprocess", preprocess);
  add("predict", predict);
  add("denormalize", denormalize);
  add("transport", transport);
  add("postprocess", postprocess);
  add("execute", execute);
  add("delay", delay);
  add("tick_jitter", tick_jitter);
  add("tick_period", tick_period);
  return j;
}

nlohmann::ordered_json RunnerReport::to_json(bool with_trajectory) const {
  nlohmann::ordered_json j;
  j["stop_reason"] = stop_reason;
  j["wall_s"] = wall_s;
  j["ticks"] = ticks;
  j["missed_ticks"] = missed_ticks;
  j["holds"] = holds;
  j["sensor_problems"] = sensor_problems;
  j["last_sensor_problem"] = last_sensor_problem;
  j["stale_commands_executed"] = stale_commands_executed;
  j["schedule"] = {{"chunks", schedule.chunks},
                   {"executed", schedule.executed},
                   {"stale_rows", schedule.stale_rows},
                   {"underruns", schedule.underruns},
                   {"unused_rows", schedule.unused_rows}};
  j["stages"] = stages.to_json();
  nlohmann::ordered_json eps = nlohmann::ordered_json::array();
  for (const EpisodeOutcome& e : episodes)
    eps.push_back(
        {{"episode", e.episode}, {"success", e.success}, {"steps", e.steps}, {"duration_s", e.duration_s}});
  j["episodes"] = eps;
  if (with_trajectory) {
    nlohmann::ordered_json t = nlohmann::ordered_json::array();
    for (const TickRecord& r : trajectory)
      t.push_back({{"t", r.t}, {"chunk", r.chunk}, {"row", r.row}, {"raw", r.raw}, {"command", r.command}});
    j["trajectory"] = t;
  }
  return j;
}

DeploymentRunner::DeploymentRunner(Policy& policy, Operator& op,
                                   std::unique_ptr<postprocess::PostProcessor> postprocessor,
                                   RunnerOptions options)
    : policy_(policy), operator_(op), postprocessor_(std::move(postprocessor)), o_(std::move(options)) {
  try {
    o_.validate();
  } catch (const ConfigError& e) {
    throw ConfigError(fmt::format("runtime.{}", e.what()));
  }
  const PolicyInfo& p = policy_.info();
  const OperatorInfo& r = operator_.info();
  if (const std::string why = p.rtc.refusal(o_.rtc.route); !why.empty())
    throw ConfigError(fmt::format("runtime.rtc.route: '{}' cannot be honoured by policy {}: {}",
                                  to_string(o_.rtc.route), p.name, why));
  if (p.action_dim != r.action_dim)
    throw ConfigError(fmt::format("runtime: policy {} acts in {} dimensions, operator {} takes {}", p.name,
                                  p.action_dim, r.name, r.action_dim));
  const double hz = o_.control_hz > 0 ? o_.control_hz : r.control_hz;
  if (!(hz > 0))
    throw ConfigError(fmt::format("runtime.control_hz: operator {} has no control rate; set it", r.name));
  schedule_.horizon = p.action_horizon;
  schedule_.action_dim = p.action_dim;
  schedule_.period_s = 1.0 / hz;
  schedule_.execute_steps =
      o_.execute_steps > 0
          ? o_.execute_steps
          : (o_.asynchronous ? std::max<int64_t>(1, p.action_horizon / 2) : p.action_horizon);
  if (schedule_.execute_steps > p.action_horizon)
    throw ConfigError(fmt::format("runtime.execute_steps: {} exceeds the policy's horizon H = {}",
                                  schedule_.execute_steps, p.action_horizon));
  schedule_.asynchronous = o_.asynchronous;
  schedule_.rtc = o_.rtc;
  if (postprocessor_ && (postprocessor_->layout().horizon != p.action_horizon ||
                         postprocessor_->layout().action_dim != p.action_dim))
    throw ConfigError(
        fmt::format("runtime: the post-processor is built for [{}, {}], the policy plans [{}, {}]",
                    postprocessor_->layout().horizon, postprocessor_->layout().action_dim, p.action_horizon,
                    p.action_dim));
}

DeploymentRunner::~DeploymentRunner() = default;

// One run: the state shared by the control thread and the inference thread, and the phases.
class DeploymentRunner::Run {
 public:
  explicit Run(DeploymentRunner& r) : r_(r), schedule_(r.schedule_), dt_(r.schedule_.period_s) {}

  ~Run() { finish(); }

  RunnerReport execute() {
    setup();
    try {
      loop();
    } catch (...) {
      finish();
      throw;
    }
    finish();
    report_.schedule = schedule_.stats();
    report_.wall_s = monotonic_seconds() - t0_;
    if (worker_error_) std::rethrow_exception(worker_error_);
    return std::move(report_);
  }

 private:
  struct Job {
    Sample observation;
    PolicyRequest request;
    double t_obs = 0;
    uint64_t generation = 0;
  };
  struct Result {
    std::vector<double> commands;
    Array raw;
    Array model_actions;
    double t_obs = 0, t_ready = 0;
    uint64_t generation = 0;
  };

  void setup() {
    const double run_s = r_.o_.duration_s > 0 ? r_.o_.duration_s : 3600.0;
    const size_t ticks = static_cast<size_t>(std::min(run_s / dt_ + 2, 1e6));
    report_.stages.reserve(ticks, ticks / static_cast<size_t>(schedule_.options().execute_steps) + 2);
    if (r_.o_.record_trajectory) report_.trajectory.reserve(ticks);
    command_.assign(static_cast<size_t>(schedule_.options().action_dim), 0.0);
    r_.policy_.reset();
    if (r_.postprocessor_) r_.postprocessor_->reset();
    r_.operator_.start(r_.o_.seed);
    operator_started_ = true;
    raise_priority();
    if (r_.o_.asynchronous) worker_ = std::thread([this] { inference_thread(); });
    wait_for_sensors();
    t0_ = monotonic_seconds();
    episode_start_ = t0_;
  }

  void loop() {
    double last_wake = 0;
    for (int64_t k = 0;; ++k) {
      double tick = t0_ + static_cast<double>(k) * dt_;
      wait_for_tick(tick);
      double now = monotonic_seconds();
      if (now - tick > dt_) {  // woke up a period late or more: skip to the current tick
        const int64_t behind = static_cast<int64_t>(std::floor((now - tick) / dt_));
        report_.missed_ticks += behind;
        k += behind;
        tick = t0_ + static_cast<double>(k) * dt_;
      }
      report_.stages.tick_jitter.add(std::abs(now - tick));
      if (last_wake > 0) report_.stages.tick_period.add(now - last_wake);
      last_wake = now;
      ++report_.ticks;
      if (r_.o_.duration_s > 0 && tick - t0_ >= r_.o_.duration_s) {
        report_.stop_reason = "duration";
        return;
      }
      const EpisodeStep ep = episode_bookkeeping(tick);
      if (ep == EpisodeStep::kStop) return;
      if (ep == EpisodeStep::kBegan) continue;  // the new episode's first tick is the next one
      install_finished(tick);
      Sample obs;
      const double t_obs = observe(now, &obs);
      if (t_obs < 0 && r_.o_.on_sensor_loss == SensorLossAction::kStop) {
        report_.stop_reason = fmt::format("sensor loss: {}", report_.last_sensor_problem);
        return;
      }
      if (t_obs >= 0 && !in_flight() && schedule_.wants_request(tick)) {
        if (!request(std::move(obs), t_obs, tick)) return;
        if (!r_.o_.asynchronous) {
          // The robot held while the chunk was computed; execution resumes at the next tick.
          const int64_t next = std::max<int64_t>(k + 1, std::llround((sync_start_ - t0_) / dt_));
          report_.holds += next - k - 1;  // the robot held while waiting
          k = next - 1;
          install_sync(t0_ + static_cast<double>(next) * dt_);
          continue;
        }
      }
      execute(tick, t_obs >= 0);
    }
  }

  // SCHED_FIFO for the control thread only (the inference thread keeps normal scheduling).
  void raise_priority() {
    if (r_.o_.realtime_priority <= 0) return;
    pthread_getschedparam(pthread_self(), &old_policy_, &old_param_);
    sched_param p{};
    p.sched_priority = static_cast<int>(r_.o_.realtime_priority);
    if (const int rc = pthread_setschedparam(pthread_self(), SCHED_FIFO, &p); rc != 0) {
      log_warn(
          "runtime.realtime_priority {}: SCHED_FIFO refused ({}); the control loop runs with normal "
          "scheduling",
          r_.o_.realtime_priority, std::strerror(rc));
      return;
    }
    priority_raised_ = true;
  }

  void wait_for_tick(double tick) const {
    const double spin = r_.o_.spin_s;
    if (spin > 0) {
      sleep_until_monotonic(tick - spin);
      while (monotonic_seconds() < tick) {
      }
    } else {
      sleep_until_monotonic(tick);
    }
  }

  void finish() noexcept {
    if (priority_raised_) {
      pthread_setschedparam(pthread_self(), old_policy_, &old_param_);
      priority_raised_ = false;
    }
    {
      std::lock_guard lock(mutex_);
      stopping_ = true;
    }
    cv_.notify_all();
    if (worker_.joinable()) worker_.join();
    if (operator_started_) {
      try {
        r_.operator_.hold(monotonic_seconds());
      } catch (...) {
      }
      r_.operator_.stop();
      operator_started_ = false;
    }
  }

  enum class EpisodeStep { kRunning, kBegan, kStop };

  EpisodeStep episode_bookkeeping(double tick) {
    const EpisodeStatus st = r_.operator_.episode_status();
    if (!st.done) return EpisodeStep::kRunning;
    report_.episodes.push_back({st.episode, st.success, st.steps, tick - episode_start_});
    log_info("episode {}: {} after {} steps", st.episode, st.success ? "success" : "failure", st.steps);
    if (r_.o_.episodes > 0 && static_cast<int64_t>(report_.episodes.size()) >= r_.o_.episodes) {
      report_.stop_reason = "episodes";
      return EpisodeStep::kStop;
    }
    {
      std::lock_guard lock(mutex_);
      ++generation_;  // a prediction still in flight belongs to the old episode
      result_.reset();
    }
    wait_idle();
    r_.policy_.reset();
    if (r_.postprocessor_) r_.postprocessor_->reset();
    schedule_.reset();
    r_.operator_.begin_episode(r_.o_.seed + static_cast<uint64_t>(report_.episodes.size()));
    wait_for_sensors();
    episode_start_ = monotonic_seconds();
    return EpisodeStep::kBegan;
  }

  // Streams start (and restart after a new episode) with their latency: wait until a first
  // synchronized observation exists instead of reporting that as a sensor problem.
  void wait_for_sensors() {
    const double deadline = monotonic_seconds() + kSensorStartTimeout;
    SyncResult s;
    for (;;) {
      Sample obs;
      s = r_.operator_.observe(monotonic_seconds(), &obs);
      if (s.ok()) return;
      if (monotonic_seconds() > deadline) break;
      sleep_until_monotonic(monotonic_seconds() + 1e-3);
    }
    throw Error(fmt::format("operator {}: no synchronized observation within {} s of its start: {} ({})",
                            r_.operator_.info().name, kSensorStartTimeout, s.detail, to_string(s.problem)));
  }

  // The observation's stamp, or -1 on a sensor problem (recorded; hold mode drops the chunk).
  double observe(double now, Sample* obs) {
    Stopwatch sw;
    const SyncResult s = r_.operator_.observe(now, obs);
    report_.stages.observe.add(sw.elapsed_s());
    if (s.ok()) return s.t_obs;
    ++report_.sensor_problems;
    report_.last_sensor_problem = fmt::format("{} ({})", s.detail, to_string(s.problem));
    if (report_.sensor_problems == 1 || report_.sensor_problems % 100 == 0)
      log_warn("sensor problem #{}: {}", report_.sensor_problems, report_.last_sensor_problem);
    schedule_.reset();  // blind: never continue a plan open loop
    return -1;
  }

  bool in_flight() {
    std::lock_guard lock(mutex_);
    return job_.has_value() || busy_ || result_.has_value();
  }

  // false: the inference thread failed (the run ends and run() rethrows).
  bool request(Sample obs, double t_obs, double tick) {
    Job job;
    job.observation = std::move(obs);
    job.request.noise_seed = Rng(r_.o_.seed).fork(chunk_counter_++).next_u64();
    job.request.rtc = schedule_.rtc_inputs(t_obs);
    job.t_obs = t_obs;
    schedule_.on_request(tick, t_obs);
    if (!r_.o_.asynchronous) {
      r_.operator_.hold(tick);
      ++report_.holds;
      job.generation = generation_;
      // The chunk will start at the first tick after it is ready; post-processing plans its
      // timestamps from there (1 ms margin for the post-processing itself).
      Result res =
          predict(job, [this] { return t0_ + std::ceil((monotonic_seconds() + 1e-3 - t0_) / dt_) * dt_; });
      sync_start_ = res.t_obs;
      std::lock_guard lock(mutex_);
      result_ = std::move(res);
      return true;
    }
    std::lock_guard lock(mutex_);
    if (worker_error_) {
      report_.stop_reason = "inference error";
      return false;
    }
    job.generation = generation_;
    job_ = std::move(job);
    cv_.notify_all();
    return true;
  }

  // Runs on the inference thread (or inline when synchronous, where `start` gives the time the
  // chunk's row 0 will execute at, known only once the policy answered).
  template <class StartFn>
  Result predict(const Job& job, StartFn start) {
    Stopwatch sw;
    PolicyOutput out = r_.policy_.predict(job.observation, job.request);
    const double predict_s = sw.elapsed_s();
    const ScheduleOptions& so = schedule_.options();
    if (out.actions.ndim() != 2 || out.actions.dim(0) != so.horizon || out.actions.dim(1) != so.action_dim)
      throw Error(fmt::format("policy {} returned actions {} (expected [{}, {}])", r_.policy_.info().name,
                              out.actions.describe(), so.horizon, so.action_dim));
    Result res;
    res.raw = out.actions.to(DType::kFloat32);
    res.model_actions = std::move(out.model_actions);
    res.t_obs = start();
    res.generation = job.generation;
    sw.restart();
    const std::span<const float> a = res.raw.span<float>();
    if (r_.postprocessor_) {
      reference_.reshape(so.horizon, so.action_dim, false);
      reference_.start_time_s = res.t_obs;
      reference_.period_s = so.period_s;
      std::copy(a.begin(), a.end(), reference_.positions.begin());
      r_.postprocessor_->process(reference_, &processed_);
      res.commands = processed_.positions;
    } else {
      res.commands.assign(a.begin(), a.end());
    }
    const double post_s = sw.elapsed_s();
    res.t_ready = monotonic_seconds();
    std::lock_guard lock(mutex_);
    report_.stages.preprocess.add(out.timing.preprocess_s);
    report_.stages.predict.add(out.timing.model_s > 0 ? out.timing.model_s : predict_s);
    report_.stages.denormalize.add(out.timing.denormalize_s);
    report_.stages.transport.add(out.timing.transport_s);
    report_.stages.postprocess.add(post_s);
    report_.stages.delay.add(res.t_ready - job.t_obs);
    return res;
  }

  void inference_thread() {
    for (;;) {
      Job job;
      {
        std::unique_lock lock(mutex_);
        cv_.wait(lock, [&] { return stopping_ || job_.has_value(); });
        if (stopping_) return;
        job = std::move(*job_);
        job_.reset();
        busy_ = true;
      }
      try {
        Result res = predict(job, [&] { return job.t_obs; });
        std::lock_guard lock(mutex_);
        busy_ = false;
        if (res.generation == generation_) result_ = std::move(res);
      } catch (...) {
        std::lock_guard lock(mutex_);
        busy_ = false;
        worker_error_ = std::current_exception();
      }
      idle_cv_.notify_all();
    }
  }

  void wait_idle() {
    std::unique_lock lock(mutex_);
    job_.reset();
    idle_cv_.wait(lock, [&] { return !busy_; });
    result_.reset();
  }

  void install_finished(double tick) {
    std::optional<Result> res;
    {
      std::lock_guard lock(mutex_);
      if (worker_error_) std::rethrow_exception(worker_error_);
      if (!result_ || result_->generation != generation_) return;
      res = std::move(result_);
      result_.reset();
    }
    (void)tick;
    install(*res, res->t_obs, res->t_ready);
  }

  void install_sync(double start) {
    std::optional<Result> res;
    {
      std::lock_guard lock(mutex_);
      res = std::move(result_);
      result_.reset();
    }
    if (res) install(*res, start, start);
  }

  void install(Result& res, double t_obs, double t_ready) {
    schedule_.install(res.commands, std::move(res.model_actions), t_obs, t_ready);
    raw_ = std::move(res.raw);
  }

  void execute(double tick, bool observed) {
    CommandRecord rec;
    const bool have = observed && schedule_.command_at(tick, command_, &rec);
    Stopwatch sw;
    if (have) {
      // The invariant the tests check: a command's tick is never before its chunk arrived and
      // lies within half a period of the time its row was planned for.
      if (tick < rec.ready_s - 1e-9 || std::abs(tick - rec.planned_s) > dt_ / 2 + 1e-9)
        ++report_.stale_commands_executed;
      r_.operator_.send(command_, tick);
    } else {
      r_.operator_.hold(tick);
      ++report_.holds;
    }
    report_.stages.execute.add(sw.elapsed_s());
    if (r_.o_.record_trajectory) {
      TickRecord t;
      t.t = tick - t0_;
      if (have) {
        t.chunk = rec.chunk;
        t.row = rec.row;
        const int64_t d = schedule_.options().action_dim;
        const std::span<const float> raw = raw_.span<float>();
        t.raw.assign(raw.begin() + rec.row * d, raw.begin() + (rec.row + 1) * d);
        t.command.assign(command_.begin(), command_.end());
      }
      report_.trajectory.push_back(std::move(t));
    }
  }

  DeploymentRunner& r_;
  ActionChunkSchedule schedule_;
  double dt_;
  double t0_ = 0, episode_start_ = 0;
  bool operator_started_ = false;
  bool priority_raised_ = false;
  int old_policy_ = SCHED_OTHER;
  sched_param old_param_{};
  RunnerReport report_;
  std::vector<double> command_;
  Array raw_;
  uint64_t chunk_counter_ = 0;
  double sync_start_ = 0;
  postprocess::Trajectory reference_, processed_;  // the inference thread's

  std::mutex mutex_;
  std::condition_variable cv_, idle_cv_;
  std::optional<Job> job_;
  std::optional<Result> result_;
  bool busy_ = false;
  bool stopping_ = false;
  uint64_t generation_ = 0;
  std::exception_ptr worker_error_;
  std::thread worker_;
};

RunnerReport DeploymentRunner::run() {
  Run run(*this);
  return run.execute();
}

}  // namespace fluxvla::runtime
