// Google Benchmark micro-benchmarks of trajectory post-processing (C++ side only; the comparison
// with OSQP and Ruckig on the same inputs is bench/postprocess_compare.py, which drives
// `fluxvla postprocess bench`). Write JSON with --benchmark_out=FILE --benchmark_out_format=json.
#include <benchmark/benchmark.h>

#include <cmath>
#include <memory>
#include <vector>

#include "fluxvla/core/config_io.h"
#include "fluxvla/core/registry.h"
#include "fluxvla/core/rng.h"
#include "fluxvla/runtime/postprocess/jerk_profile.h"
#include "fluxvla/runtime/postprocess/joint_qp.h"
#include "fluxvla/runtime/postprocess/post_processor.h"
#include "fluxvla/runtime/postprocess/postprocess.h"

namespace {

using namespace fluxvla;
using namespace fluxvla::postprocess;

std::vector<Trajectory> stream(int chunks, int H, int D, double dt) {
  Rng rng(7);
  std::vector<double> amp(D), freq(D), phase(D), offset(D);
  for (int d = 0; d < D; ++d) {
    amp[d] = rng.uniform(0.2, 0.8);
    freq[d] = rng.uniform(0.3, 1.5);
    phase[d] = rng.uniform(0, 6.28);
    offset[d] = rng.uniform(-1, 1);
  }
  std::vector<Trajectory> out;
  for (int c = 0; c < chunks; ++c) {
    Trajectory t = Trajectory::zeros(H, D, c * 10 * dt, dt, false);
    for (int r = 0; r < H; ++r) {
      for (int d = 0; d < D; ++d) {
        t.positions[r * D + d] = offset[d] + amp[d] * std::sin(2 * M_PI * freq[d] * t.time_at(r) + phase[d]) +
                                 0.003 * rng.normal();
      }
    }
    out.push_back(std::move(t));
  }
  return out;
}

void run_processor(benchmark::State& state, const char* yaml) {
  Registry registry;
  register_postprocess(registry);
  auto pp = registry.build<PostProcessor>(parse_yaml(yaml), "postprocess", TrajectoryLayout{50, 12});
  const auto chunks = stream(64, 50, 12, 1.0 / 30);
  Trajectory out;
  size_t i = 0;
  for (auto _ : state) {
    pp->process(chunks[i++ % chunks.size()], &out);
    benchmark::DoNotOptimize(out.positions.data());
  }
}

void BM_JointMpc_12x50(benchmark::State& state) {
  run_processor(state, state.range(0) == 1
                           ? "{type: JointMpc, period_s: 0.03333333333333333}"
                           : "{type: JointMpc, period_s: 0.03333333333333333, num_threads: 2}");
}
BENCHMARK(BM_JointMpc_12x50)->Arg(1)->Arg(2)->Unit(benchmark::kMicrosecond)->UseRealTime();

void BM_JerkLimitedFilter_12x50(benchmark::State& state) {
  run_processor(
      state, state.range(0) == 1 ? "{type: JerkLimitedFilter}" : "{type: JerkLimitedFilter, num_threads: 2}");
}
BENCHMARK(BM_JerkLimitedFilter_12x50)->Arg(1)->Arg(2)->Unit(benchmark::kMicrosecond)->UseRealTime();

// Settle mode: H - 1 + settle_steps (15) plans per joint, the resampling reusing them.
void BM_JerkLimitedFilterSettle_12x50(benchmark::State& state) {
  run_processor(state, "{type: JerkLimitedFilter, mode: settle}");
}
BENCHMARK(BM_JerkLimitedFilterSettle_12x50)->Unit(benchmark::kMicrosecond)->UseRealTime();

void BM_JointQp_1x50(benchmark::State& state) {
  const auto chunks = stream(64, 50, 1, 1.0 / 30);
  JointQp qp(50, 1.0 / 30, {}, {5, 20, 20});
  size_t i = 0;
  int64_t iterations = 0;
  for (auto _ : state) {
    const Trajectory& c = chunks[i++ % chunks.size()];
    iterations += qp.solve(c.positions.data(), {c.positions[0], 0, 0}, -1).iterations;
  }
  state.counters["ipm_iterations"] =
      benchmark::Counter(static_cast<double>(iterations), benchmark::Counter::kAvgIterations);
}
BENCHMARK(BM_JointQp_1x50)->Unit(benchmark::kMicrosecond);

// One time-optimal plan from random admissible starts: the closed-form selection (plan_to_rest)
// and the sampled search it replaced (plan_to_rest_by_search, kept as the tests' reference).
template <ProfileStatus (*Plan)(const JointState&, double, const KinematicLimits&, JerkProfile*)>
void plan_random(benchmark::State& state) {
  Rng rng(3);
  std::vector<JointState> starts(256);
  std::vector<double> targets(256);
  const KinematicLimits l{5, 20, 20};
  for (size_t k = 0; k < starts.size(); ++k) {
    do {
      starts[k] = {rng.uniform(-1, 1), rng.uniform(-5, 5), rng.uniform(-20, 20)};
    } while (!is_admissible_start(starts[k], l));
    targets[k] = rng.uniform(-1, 1);
  }
  JerkProfile p;
  size_t i = 0;
  for (auto _ : state) {
    Plan(starts[i % 256], targets[i % 256], l, &p);
    benchmark::DoNotOptimize(p.num_phases);
    ++i;
  }
}

void BM_PlanToRest(benchmark::State& state) { plan_random<plan_to_rest>(state); }
BENCHMARK(BM_PlanToRest)->Unit(benchmark::kNanosecond);

void BM_PlanToRestBySearch(benchmark::State& state) { plan_random<plan_to_rest_by_search>(state); }
BENCHMARK(BM_PlanToRestBySearch)->Unit(benchmark::kNanosecond);

}  // namespace

BENCHMARK_MAIN();
