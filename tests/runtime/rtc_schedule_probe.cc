// A probe of the runtime's chunk schedule and RTC alignment for tests/interop/test_rtc_alignment.py,
// which replays random schedules through it and through an independent numpy reimplementation.
// stdin: {"horizon", "dim", "period", "execute_steps", "asynchronous", "route", "prefix_steps",
// "events": [...]}; stdout: one JSON result per event. Events:
//   {"op": "align", "previous": [[...]], "t_ref", "t_query", "period", "rows"}
//   {"op": "wants", "t"}  {"op": "request", "t", "t_obs"}  {"op": "rtc", "t_obs"}
//   {"op": "install", "commands": [...], "model": [[...]], "t_obs", "t_ready"}  {"op": "tick", "t"}
#include <cstdio>
#include <iostream>
#include <iterator>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "fluxvla/core/error.h"
#include "fluxvla/runtime/chunk_schedule.h"
#include "fluxvla/runtime/rtc.h"

using nlohmann::json;
using namespace fluxvla;
using namespace fluxvla::runtime;

namespace {

Array matrix(const json& m) {
  const int64_t rows = static_cast<int64_t>(m.size()), cols = static_cast<int64_t>(m.at(0).size());
  std::vector<float> v;
  for (const json& r : m)
    for (const json& x : r) v.push_back(x.get<float>());
  return Array::from_vector(v, {rows, cols});
}

json to_json(const Array& a) {
  json m = json::array();
  const auto s = a.span<float>();
  for (int64_t i = 0; i < a.dim(0); ++i) {
    json r = json::array();
    for (int64_t j = 0; j < a.dim(1); ++j) r.push_back(s[i * a.dim(1) + j]);
    m.push_back(r);
  }
  return m;
}

}  // namespace

int main() {
  try {
    const json in = json::parse(std::string(std::istreambuf_iterator<char>(std::cin), {}));
    ScheduleOptions o;
    o.horizon = in.value("horizon", 1);
    o.action_dim = in.value("dim", 1);
    o.period_s = in.value("period", 0.1);
    o.execute_steps = in.value("execute_steps", 1);
    o.asynchronous = in.value("asynchronous", true);
    o.rtc.route = parse_rtc_route(in.value("route", std::string("none")));
    o.rtc.prefix_steps = in.value("prefix_steps", 0);
    ActionChunkSchedule schedule(o);
    json out = json::array();
    for (const json& e : in.at("events")) {
      const std::string op = e.at("op");
      if (op == "align") {
        const AlignedPrefix a = align_previous_chunk(matrix(e.at("previous")), e.at("t_ref"), e.at("t_query"),
                                                     e.at("period"), e.at("rows"));
        out.push_back({{"prefix", to_json(a.prefix)}, {"remaining", a.remaining}, {"delta", a.delta}});
      } else if (op == "wants") {
        out.push_back({{"wants", schedule.wants_request(e.at("t"))}});
      } else if (op == "request") {
        schedule.on_request(e.at("t"), e.at("t_obs"));
        out.push_back(json::object());
      } else if (op == "rtc") {
        const RtcInputs r = schedule.rtc_inputs(e.at("t_obs"));
        json j = {{"route", to_string(r.route)}, {"prefix_length", r.prefix_length}};
        if (r.prefix.numel() > 0) j["prefix"] = to_json(r.prefix);
        out.push_back(j);
      } else if (op == "install") {
        const std::vector<double> c = e.at("commands").get<std::vector<double>>();
        const Array m = e.contains("model") ? matrix(e.at("model")) : Array();
        out.push_back({{"stale", schedule.install(c, m, e.at("t_obs"), e.at("t_ready"))}});
      } else if (op == "tick") {
        std::vector<double> cmd(static_cast<size_t>(o.action_dim));
        CommandRecord rec;
        const bool ok = schedule.command_at(e.at("t"), cmd, &rec);
        json j = {{"executed", ok}};
        if (ok) j.update({{"command", cmd}, {"chunk", rec.chunk}, {"row", rec.row}});
        out.push_back(j);
      } else {
        throw InvalidArgument("unknown op " + op);
      }
    }
    const ScheduleStats& s = schedule.stats();
    std::cout << json{{"results", out},
                      {"stats",
                       {{"chunks", s.chunks},
                        {"executed", s.executed},
                        {"stale_rows", s.stale_rows},
                        {"underruns", s.underruns}}}}
                     .dump()
              << "\n";
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "rtc_schedule_probe: %s\n", e.what());
    return 1;
  }
}
