#include "fluxvla/runtime/policy.h"

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/runtime/rtc.h"

namespace fluxvla::runtime {

namespace {

template <class E>
E parse_enum(std::string_view name, std::string_view what) {
  std::string known;
  for (const auto& [value, n] : EnumTraits<E>::names()) {
    if (n == name) return value;
    known += known.empty() ? std::string(n) : fmt::format(", {}", n);
  }
  throw InvalidArgument(fmt::format("unknown {} '{}' (known: {})", what, name, known));
}

template <class E>
const char* enum_name(E e) {
  for (const auto& [value, n] : EnumTraits<E>::names()) {
    if (value == e) return n.data();
  }
  return "?";
}

}  // namespace

const char* to_string(RtcRoute route) { return enum_name(route); }
RtcRoute parse_rtc_route(std::string_view name) { return parse_enum<RtcRoute>(name, "RTC route"); }
const char* to_string(RtcSchedule schedule) { return enum_name(schedule); }
RtcSchedule parse_rtc_schedule(std::string_view name) {
  return parse_enum<RtcSchedule>(name, "RTC schedule");
}

bool RtcCapabilities::supports(RtcRoute route) const { return refusal(route).empty(); }

std::string RtcCapabilities::refusal(RtcRoute route) const {
  switch (route) {
    case RtcRoute::kNone: return "";
    case RtcRoute::kPrefix: return prefix ? "" : "the policy cannot condition on a committed prefix";
    case RtcRoute::kTrainingTime:
      if (!prefix) return "the policy cannot condition on a committed prefix";
      return trained_max_delay > 1 ? ""
                                   : "the policy was not trained with simulated delays (its rtc_max_delay is "
                                     "0 or 1); use route 'prefix' for a hard prefix mask";
    case RtcRoute::kGuidanceVjp:
    case RtcRoute::kGuidanceDirect:
      return guidance ? ""
                      : "the policy has no denoising loop to guide (test-time guidance needs a flow policy)";
  }
  return "unknown route";
}

}  // namespace fluxvla::runtime
