// Helpers shared by the post-processing tests: building processors from YAML through the
// registry, random references and limits from a seed, limit checks.
#pragma once

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <string>

#include "fluxvla/core/config_io.h"
#include "fluxvla/core/registry.h"
#include "fluxvla/core/rng.h"
#include "fluxvla/runtime/postprocess/post_processor.h"
#include "fluxvla/runtime/postprocess/postprocess.h"
#include "test_support.h"

namespace fluxvla::postprocess::testing {

// The shared seed helpers (tests/test_support.h): FLUXVLA_TEST_SEED / FLUXVLA_TEST_REPEAT.
using fluxvla::testing::test_repeat;
using fluxvla::testing::test_seed;

inline const Registry& test_registry() {
  static const Registry* registry = [] {
    auto* r = new Registry();
    register_postprocess(*r);
    return r;
  }();
  return *registry;
}

inline std::unique_ptr<PostProcessor> build(const std::string& yaml, int64_t horizon, int64_t dim,
                                            const std::string& path = "inference.postprocess") {
  return test_registry().build<PostProcessor>(parse_yaml(yaml), path, TrajectoryLayout{horizon, dim});
}

// A smooth random reference with noise: [H, D], rows start at `start` with period dt.
inline Trajectory random_reference(Rng* rng, int64_t horizon, int64_t dim, double start, double dt,
                                   double amplitude = 0.5, double noise = 0.01) {
  Trajectory t = Trajectory::zeros(horizon, dim, start, dt, false);
  for (int64_t d = 0; d < dim; ++d) {
    const double offset = rng->uniform(-1, 1), amp = rng->uniform(0.1, 1.0) * amplitude;
    const double freq = rng->uniform(0.2, 2.0), phase = rng->uniform(0, 6.28);
    const bool step = rng->bernoulli(0.2);
    for (int64_t r = 0; r < horizon; ++r) {
      const double time = t.time_at(r);
      double q = offset + amp * std::sin(2 * M_PI * freq * time + phase) + noise * rng->normal();
      if (step && r >= horizon / 2) q += amplitude;  // a jump the limits must smooth
      t.positions[r * dim + d] = q;
    }
  }
  return t;
}

// Max over rows 1.. of |v|/V, |a|/A, |(a_t - a_{t-1})/dt|/J for channel d.
inline double limit_ratio(const Trajectory& t, int64_t d, double V, double A, double J) {
  double r = 0;
  for (int64_t i = 1; i < t.horizon; ++i) {
    r = std::max(r, std::fabs(t.velocity(i, d)) / V);
    r = std::max(r, std::fabs(t.acceleration(i, d)) / A);
    r = std::max(r, std::fabs(t.acceleration(i, d) - t.acceleration(i - 1, d)) / t.period_s / J);
    // Mean velocity over the step (finite difference of positions) too.
    r = std::max(r, std::fabs(t.position(i, d) - t.position(i - 1, d)) / t.period_s / V);
  }
  return r;
}

}  // namespace fluxvla::postprocess::testing
