// SimEvaluator: closed-loop evaluation of an artifact in the built-in simulation suites (the
// shared flow is ClosedLoopEvaluator's; this file resolves the tasks and builds their envs).
#include <algorithm>
#include <map>
#include <set>

#include <fmt/format.h>

#include "fluxvla/core/config_loader.h"
#include "fluxvla/core/error.h"
#include "fluxvla/core/text.h"
#include "fluxvla/eval/closed_loop_evaluator.h"
#include "fluxvla/eval/env_bridge.h"
#include "fluxvla/sim/datagen.h"

namespace fluxvla::eval {

void register_offline_evaluators(Registry& registry);

namespace {

namespace fs = std::filesystem;
using ojson = nlohmann::ordered_json;

struct SimEvaluatorOptions {
  std::vector<std::string> tasks;
  std::string suite;
  std::string task_dir = "configs/sim/tasks";
  ClosedLoopOptions common;

  template <class V>
  void visit(V& v) {
    v.field("tasks", &tasks,
            "Tasks to evaluate: names (looked up as <task_dir>/<name>.yaml) or task config files (relative "
            "to the "
            "eval config's folder, then the working directory).");
    v.field("suite", &suite, "Evaluate every task of this suite in task_dir (with or instead of `tasks`).");
    v.field("task_dir", &task_dir, "Folder of the built-in task configs (names and suites resolve here).");
    common.visit(v);
  }
  void validate() const {
    if (tasks.empty() && suite.empty()) throw ConfigError("tasks: name at least one task, or set `suite`");
    common.validate();
  }
};

// The suite of a task config without building the scene.
std::string suite_of(const fs::path& file) {
  const ConfigValue root = load_config(file.string());
  const ConfigValue* t = root.find("task") ? root.find("task") : &root;
  const ConfigValue* s = t->is_map() ? t->find("suite") : nullptr;
  return s && s->is_string() ? s->as_string() : "";
}

class SimEvaluator final : public ClosedLoopEvaluator {
 public:
  using Options = SimEvaluatorOptions;
  explicit SimEvaluator(Options o) : ClosedLoopEvaluator("SimEvaluator", o.common), o_(std::move(o)) {}

 protected:
  std::vector<TaskRef> resolve_tasks(const Registry& registry, const EvalContext& ctx) override {
    std::vector<fs::path> files;
    for (const std::string& t : o_.tasks) {
      try {
        files.push_back(sim::resolve_task_config(t, {fs::path(o_.task_dir)}, ctx.config_dir));
      } catch (const ConfigError& e) {
        throw ConfigError(fmt::format("eval.tasks: {}", e.what()));
      }
    }
    if (!o_.suite.empty()) {
      if (!fs::is_directory(o_.task_dir)) {
        throw ConfigError(fmt::format("eval.task_dir: '{}' is not a folder (needed for suite '{}')",
                                      o_.task_dir, o_.suite));
      }
      std::vector<fs::path> in_suite;
      std::set<std::string> suites;
      for (const auto& e : fs::directory_iterator(o_.task_dir)) {
        if (e.path().extension() != ".yaml") continue;
        const std::string s = suite_of(e.path());
        suites.insert(s);
        if (s == o_.suite) in_suite.push_back(e.path());
      }
      if (in_suite.empty()) {
        throw ConfigError(fmt::format("eval.suite: no task of suite '{}' in {} (suites there: {})", o_.suite,
                                      o_.task_dir,
                                      join(std::vector<std::string>(suites.begin(), suites.end()))));
      }
      std::sort(in_suite.begin(), in_suite.end());
      files.insert(files.end(), in_suite.begin(), in_suite.end());
    }
    std::vector<TaskRef> refs;
    std::set<std::string> names;
    for (const fs::path& f : files) {
      std::unique_ptr<sim::Task> task = sim::load_task(registry, f);
      if (!names.insert(task->info().name).second) continue;  // listed and in the suite
      refs.push_back({task->info().name, task->info().suite, f.string(), task->info().control_hz});
      tasks_.push_back(std::move(task));
    }
    return refs;
  }

  std::unique_ptr<EvalEnv> make_env(int64_t index, const std::vector<std::string>& policy_cameras,
                                    std::pair<int, int> size, int64_t, const EvalContext&) override {
    const sim::Task& task = *tasks_.at(static_cast<size_t>(index));
    sim::EnvOptions eo;
    eo.image_width = size.first, eo.image_height = size.second;
    eo.cameras = sim::resolve_cameras(task.info(), policy_cameras);
    return std::make_unique<SimEvalEnv>(task.make_env(eo));
  }

  ojson describe() const override { return {{"simulator", "built-in (MuJoCo)"}, {"task_dir", o_.task_dir}}; }

 private:
  Options o_;
  std::vector<std::unique_ptr<sim::Task>> tasks_;
};

}  // namespace

void register_eval(Registry& registry) {
  registry.declare_category<Evaluator>("Policy evaluations on an exported artifact.", "eval");
  register_offline_evaluators(registry);
  registry.add<Evaluator, SimEvaluator>("SimEvaluator",
                                        "Closed-loop rollouts in the built-in simulation suites: task x "
                                        "trial episodes from fixed evaluation states, "
                                        "sharded over worker processes; summary.json with Wilson intervals, "
                                        "episodes.jsonl, report.html, videos.");
  register_env_bridge_evaluator(registry);
}

}  // namespace fluxvla::eval
