#include "fluxvla/eval/sharded_evaluation.h"

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <fstream>
#include <set>
#include <thread>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/core/text.h"

namespace fluxvla::eval {

namespace fs = std::filesystem;

namespace {

fs::path results_file(const fs::path& out_dir, int64_t k) {
  return out_dir / "workers" / fmt::format("worker-{}.jsonl", k);
}
fs::path log_file(const fs::path& out_dir, int64_t k) {
  return out_dir / "workers" / fmt::format("worker-{}.log", k);
}

int64_t fault_index() {
  const char* v = std::getenv("FLUXVLA_EVAL_FAULT");
  if (v == nullptr || std::strncmp(v, "abort:", 6) != 0) return -1;
  return std::atoll(v + 6);
}

// Runs `mine` in this process, appending each result to the worker's file as it finishes.
void run_worker(int64_t k, const std::vector<EpisodeSpec>& mine, const fs::path& out_dir,
                const std::function<EpisodeFn(int64_t)>& make_worker,
                const std::function<void(EpisodeResult&&)>& on_result) {
  std::ofstream out(results_file(out_dir, k), std::ios::app);
  if (!out) throw IoError(fmt::format("cannot open {}", results_file(out_dir, k).string()));
  const EpisodeFn run = make_worker(k);
  const int64_t fault = fault_index();
  for (const EpisodeSpec& spec : mine) {
    if (spec.index == fault) {
      std::fprintf(stderr, "FLUXVLA_EVAL_FAULT: aborting before episode %lld\n",
                   static_cast<long long>(spec.index));
      std::fflush(stderr);
      std::abort();
    }
    EpisodeResult r = run(spec);
    r.worker = k;
    out << r.to_json().dump() << '\n' << std::flush;
    on_result(std::move(r));
  }
}

[[noreturn]] void child_main(int64_t k, const std::vector<EpisodeSpec>& mine, const fs::path& out_dir,
                             const std::function<EpisodeFn(int64_t)>& make_worker) {
  const int fd = ::open(log_file(out_dir, k).c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  if (fd >= 0) {
    ::dup2(fd, STDERR_FILENO);
    ::dup2(fd, STDOUT_FILENO);
    ::close(fd);
  }
  int code = 0;
  try {
    run_worker(k, mine, out_dir, make_worker, [](EpisodeResult&&) {});
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    code = 1;
  }
  std::fflush(nullptr);
  _exit(code);
}

// Finished episodes and successes in the workers' files (complete lines only; no parsing
// errors or warnings mid-run: the final read does the validation).
std::pair<int64_t, int64_t> count_finished(const fs::path& out_dir, int64_t workers) {
  int64_t n = 0, ok = 0;
  for (int64_t k = 0; k < workers; ++k) {
    std::ifstream in(results_file(out_dir, k));
    std::string line;
    while (std::getline(in, line)) {
      if (in.eof()) break;  // unterminated: still being written
      ++n;
      ok += line.find("\"success\":true") != std::string::npos ? 1 : 0;
    }
  }
  return {n, ok};
}

std::string tail_lines(const fs::path& path, size_t count) {
  std::ifstream in(path);
  std::deque<std::string> lines;
  std::string line;
  while (std::getline(in, line)) {
    lines.push_back(line);
    if (lines.size() > count) lines.pop_front();
  }
  std::vector<std::string> v(lines.begin(), lines.end());
  return join(v, "\n");
}

class ProgressLine {
 public:
  ProgressLine(const ShardOptions& o) : o_(o), start_(std::chrono::steady_clock::now()) {
    terminal_ = o.progress && ::isatty(STDERR_FILENO) != 0;
  }
  void update(int64_t finished_now, int64_t successes_now, bool force = false) {
    if (!o_.progress) return;
    const auto now = std::chrono::steady_clock::now();
    if (!force && !terminal_ && now - last_ < std::chrono::seconds(10) && finished_now == shown_) return;
    last_ = now, shown_ = finished_now;
    const int64_t done = o_.finished_before + finished_now, ok = o_.successes_before + successes_now;
    const double elapsed = std::chrono::duration<double>(now - start_).count();
    const double eta =
        finished_now > 0 ? elapsed / static_cast<double>(finished_now) * static_cast<double>(o_.total - done)
                         : -1;
    const auto [lo, hi] = wilson_interval(ok, done);
    const std::string line = fmt::format(
        "[eval] {}/{} episodes, {} successes ({:.1f}%, 95% CI {:.0f}-{:.0f}%), {:.1f}/min, ETA {}", done,
        o_.total, ok, done > 0 ? 100.0 * ok / done : 0.0, 100 * lo, 100 * hi,
        finished_now / std::max(elapsed, 1e-9) * 60, format_duration(eta));
    std::fprintf(stderr, terminal_ ? "\r%s   " : "%s\n", line.c_str());
  }
  void end() {
    if (terminal_) std::fprintf(stderr, "\n");
  }

 private:
  ShardOptions o_;
  std::chrono::steady_clock::time_point start_, last_;
  bool terminal_ = false;
  int64_t shown_ = -1;
};

}  // namespace

ShardOutcome run_sharded(const std::vector<EpisodeSpec>& pending, const ShardOptions& o,
                         const fs::path& out_dir, const std::function<EpisodeFn(int64_t)>& make_worker) {
  if (o.workers < 1) throw ConfigError(fmt::format("workers: must be >= 1 (got {})", o.workers));
  fs::create_directories(out_dir / "workers");
  std::vector<std::vector<EpisodeSpec>> assigned(static_cast<size_t>(o.workers));
  for (const EpisodeSpec& s : pending) {
    const int64_t key = o.by == ShardBy::kEpisode ? s.index : s.task;
    assigned[static_cast<size_t>(key % o.workers)].push_back(s);
  }
  for (int64_t k = 0; k < o.workers; ++k) fs::remove(results_file(out_dir, k));
  ShardOutcome outcome;
  ProgressLine progress(o);

  if (o.workers == 1) {
    // In process: a thrown error is the caller's (a config or artifact problem is not a crash);
    // the finished episodes stay in worker-0.jsonl for --resume.
    int64_t ok = 0;
    run_worker(0, assigned[0], out_dir, make_worker, [&](EpisodeResult&& r) {
      ok += r.success ? 1 : 0;
      outcome.results.push_back(std::move(r));
      progress.update(static_cast<int64_t>(outcome.results.size()), ok);
    });
    progress.end();
    return outcome;
  }

  std::fflush(nullptr);
  std::vector<pid_t> pids;
  for (int64_t k = 0; k < o.workers; ++k) {
    fs::remove(log_file(out_dir, k));
    const pid_t pid = fork();
    if (pid < 0) throw Error(fmt::format("eval: fork failed ({})", std::strerror(errno)));
    if (pid == 0) child_main(k, assigned[static_cast<size_t>(k)], out_dir, make_worker);
    pids.push_back(pid);
  }
  std::vector<int> status(pids.size(), -1);
  size_t running = pids.size();
  while (running > 0) {
    for (size_t k = 0; k < pids.size(); ++k) {
      int st = 0;
      if (status[k] == -1 && waitpid(pids[k], &st, WNOHANG) == pids[k]) status[k] = st, --running;
    }
    const auto [n, ok] = count_finished(out_dir, o.workers);
    progress.update(n, ok);
    if (running > 0) std::this_thread::sleep_for(std::chrono::milliseconds(300));
  }
  const auto [n, ok] = count_finished(out_dir, o.workers);
  progress.update(n, ok, true);
  progress.end();

  for (int64_t k = 0; k < o.workers; ++k) {
    std::vector<EpisodeResult> mine = read_episode_results(results_file(out_dir, k));
    std::set<int64_t> reported;
    for (EpisodeResult& r : mine) reported.insert(r.index), outcome.results.push_back(std::move(r));
    const int st = status[static_cast<size_t>(k)];
    if (WIFEXITED(st) && WEXITSTATUS(st) == 0 && reported.size() == assigned[static_cast<size_t>(k)].size())
      continue;
    WorkerFailure f;
    f.worker = k;
    f.status = WIFSIGNALED(st)
                   ? fmt::format("killed by signal {} ({})", WTERMSIG(st), strsignal(WTERMSIG(st)))
                   : fmt::format("exit status {}", WEXITSTATUS(st));
    f.log = log_file(out_dir, k);
    f.error = tail_lines(f.log, 12);
    for (const EpisodeSpec& s : assigned[static_cast<size_t>(k)])
      if (!reported.count(s.index)) f.unfinished.push_back(s);
    outcome.failures.push_back(std::move(f));
  }
  return outcome;
}

}  // namespace fluxvla::eval
