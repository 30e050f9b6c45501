// Real-Time Chunking at run time (DESIGN.md section 8, seed section 3.7): the options of the
// RTC context and the alignment of the previous chunk to a new query time.
//
// Alignment: the previous chunk P (model space, [H, D_m]) was planned from t_ref with period dt
// (row i for t_ref + i * dt). A new query at t_query sees it shifted by the fractional
// delta = (t_query - t_ref) / dt; row j of the aligned prefix is P linearly resampled at
// delta + j. `remaining` counts the rows with delta + j <= H - 1 (the ones P still plans);
// rows past it repeat the last resampled value (guidance weights vanish there). The prefix
// length d (rows the robot will have executed from P before the new chunk can take over) is
// clamped to `remaining`. delta < 0 (a query older than the chunk) is an InvalidArgument.
// Thread-safety: value types and pure functions.
#pragma once

#include <cstdint>

#include "fluxvla/core/options.h"
#include "fluxvla/core/sample.h"
#include "fluxvla/runtime/policy.h"

namespace fluxvla {
template <>
struct EnumTraits<runtime::RtcRoute> {
  static std::vector<std::pair<runtime::RtcRoute, std::string_view>> names() {
    return {{runtime::RtcRoute::kNone, "none"},
            {runtime::RtcRoute::kPrefix, "prefix"},
            {runtime::RtcRoute::kTrainingTime, "training_time"},
            {runtime::RtcRoute::kGuidanceVjp, "guidance_vjp"},
            {runtime::RtcRoute::kGuidanceDirect, "guidance_direct"}};
  }
};
template <>
struct EnumTraits<runtime::RtcSchedule> {
  static std::vector<std::pair<runtime::RtcSchedule, std::string_view>> names() {
    return {{runtime::RtcSchedule::kExp, "exp"},
            {runtime::RtcSchedule::kLinear, "linear"},
            {runtime::RtcSchedule::kOnes, "ones"},
            {runtime::RtcSchedule::kZeros, "zeros"}};
  }
};
}  // namespace fluxvla

namespace fluxvla::runtime {

struct RtcOptions {
  RtcRoute route = RtcRoute::kNone;
  RtcSchedule schedule = RtcSchedule::kExp;
  double max_guidance_weight = 5.0;
  int64_t prefix_steps = 0;  // 0: from the measured delay

  template <class V>
  void visit(V& v) {
    v.field("route", &route,
            "none | prefix (hard prefix mask) | training_time (prefix on a policy trained with simulated "
            "delays) | guidance_vjp | guidance_direct (test-time guidance). A route the policy cannot "
            "honour is an error at construction.");
    v.field("schedule", &schedule, "Guidance weights over the chunk: exp | linear | ones | zeros.");
    v.field("max_guidance_weight", &max_guidance_weight, "Upper clip of the guidance gain (> 0).");
    v.field("prefix_steps", &prefix_steps,
            "d: committed rows of each new chunk (>= 0; 0: ceil(measured delay / period), the largest "
            "of the last 8 chunks' delays).");
  }
  void validate() const;  // ConfigError naming the key
};

struct AlignedPrefix {
  Array prefix;           // float32 [rows, D_m]
  int64_t remaining = 0;  // rows of P still planned at t_query
  double delta = 0;       // (t_query - t_ref) / dt
};

// `previous` float32 [H, D_m]; `rows` >= 1 rows of output; `period_s` > 0.
AlignedPrefix align_previous_chunk(const Array& previous, double t_ref, double t_query, double period_s,
                                   int64_t rows);

// d = ceil(delay / period - 1e-9), at least 0 (a delay of exactly k periods commits k rows).
int64_t delay_steps(double delay_s, double period_s);

}  // namespace fluxvla::runtime
