#include "fluxvla/data/lerobot/stats.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "fluxvla/core/error.h"
#include "fluxvla/core/text.h"
#include "fluxvla/io/parquet/reader.h"

namespace fluxvla::data::lerobot {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// Flattens a nested JSON list of numbers; records the nesting shape.
void flatten(const json& v, std::vector<double>* out, Shape* shape, size_t depth, const std::string& where) {
  if (v.is_number()) {
    out->push_back(v.get<double>());
    return;
  }
  if (!v.is_array())
    throw FormatError(fmt::format("{}: expected numbers, got {}", where, v.dump().substr(0, 40)));
  if (shape->size() == depth) shape->push_back(static_cast<int64_t>(v.size()));
  for (const auto& x : v) flatten(x, out, shape, depth + 1, where);
}

FeatureStats parse_feature_stats(const json& stats, const std::string& where) {
  if (!stats.is_object()) throw FormatError(where + ": expected an object of statistics");
  FeatureStats f;
  for (const auto& [name, value] : stats.items()) {
    std::vector<double> flat;
    Shape shape;
    flatten(value, &flat, &shape, 0, where + "." + name);
    if (name != "count") {
      if (!f.shape.empty() && shape_numel(shape) != shape_numel(f.shape)) {
        throw FormatError(fmt::format("{}: '{}' has {} values, other statistics have {}", where, name,
                                      shape_numel(shape), shape_numel(f.shape)));
      }
      if (f.shape.empty()) f.shape = shape;
    }
    f.values[name] = std::move(flat);
  }
  return f;
}

DatasetStats parse_stats_object(const json& j, const std::string& where) {
  if (!j.is_object()) throw FormatError(where + ": expected an object of features");
  DatasetStats out;
  for (const auto& [feature, stats] : j.items())
    out[feature] = parse_feature_stats(stats, where + ": " + feature);
  return out;
}

double count_of(const FeatureStats& f) {
  const auto it = f.values.find("count");
  if (it == f.values.end() || it->second.empty()) return 0;
  return it->second[0];
}

}  // namespace

const std::vector<double>& FeatureStats::get(const std::string& stat) const {
  const auto it = values.find(stat);
  if (it == values.end()) {
    std::vector<std::string> names;
    for (const auto& [k, v] : values) names.push_back(k);
    throw FormatError(fmt::format("no statistic '{}'; present: {}", stat, join(names)));
  }
  return it->second;
}

DatasetStats aggregate_stats(const std::vector<DatasetStats>& episodes) {
  std::map<std::string, std::vector<const FeatureStats*>> by_feature;
  for (const auto& e : episodes) {
    for (const auto& [k, f] : e) by_feature[k].push_back(&f);
  }
  DatasetStats out;
  for (const auto& [key, list] : by_feature) {
    FeatureStats agg;
    agg.shape = list[0]->shape;
    const size_t n = static_cast<size_t>(shape_numel(agg.shape));
    double total = 0;
    for (const FeatureStats* f : list) total += count_of(*f);
    auto vec = [&](const FeatureStats& f, const std::string& s) -> const std::vector<double>& {
      const auto& v = f.get(s);
      if (v.size() != n) {
        throw FormatError(fmt::format("feature '{}': '{}' has {} values in one episode, {} in another", key,
                                      s, v.size(), n));
      }
      return v;
    };
    std::vector<double> mean(n, 0.0), var(n, 0.0), lo(n, INFINITY), hi(n, -INFINITY);
    const bool have_moments = list[0]->has("mean") && list[0]->has("std");
    if (have_moments && total > 0) {
      for (const FeatureStats* f : list) {
        const double c = count_of(*f);
        const auto& m = vec(*f, "mean");
        for (size_t i = 0; i < n; ++i) mean[i] += c * m[i] / total;
      }
      for (const FeatureStats* f : list) {
        const double c = count_of(*f);
        const auto& m = vec(*f, "mean");
        const auto& s = vec(*f, "std");
        for (size_t i = 0; i < n; ++i)
          var[i] += c * (s[i] * s[i] + (m[i] - mean[i]) * (m[i] - mean[i])) / total;
      }
      std::vector<double> std_dev(n);
      for (size_t i = 0; i < n; ++i) std_dev[i] = std::sqrt(var[i]);
      agg.values["mean"] = mean;
      agg.values["std"] = std_dev;
    }
    if (list[0]->has("min") && list[0]->has("max")) {
      for (const FeatureStats* f : list) {
        const auto& a = vec(*f, "min");
        const auto& b = vec(*f, "max");
        for (size_t i = 0; i < n; ++i) {
          lo[i] = std::min(lo[i], a[i]);
          hi[i] = std::max(hi[i], b[i]);
        }
      }
      agg.values["min"] = lo;
      agg.values["max"] = hi;
    }
    for (const char* q : {"q01", "q10", "q50", "q90", "q99"}) {
      if (!list[0]->has(q) || total <= 0) continue;
      std::vector<double> acc(n, 0.0);
      for (const FeatureStats* f : list) {
        const double c = count_of(*f);
        const auto& v = vec(*f, q);
        for (size_t i = 0; i < n; ++i) acc[i] += c * v[i] / total;
      }
      agg.values[q] = acc;
    }
    agg.values["count"] = {total};
    out[key] = std::move(agg);
  }
  return out;
}

DatasetStats load_stats(const fs::path& root, const DatasetInfo& info) {
  if (info.version == FormatVersion::kV30) {
    const fs::path path = root / "meta" / "stats.json";
    std::ifstream in(path);
    if (!in) throw IoError(fmt::format("{}: cannot open", path.string()));
    std::stringstream buffer;
    buffer << in.rdbuf();
    try {
      return parse_stats_object(json::parse(buffer.str()), path.string());
    } catch (const json::parse_error& e) {
      throw FormatError(fmt::format("{}: invalid JSON: {}", path.string(), e.what()));
    }
  }
  std::vector<DatasetStats> episodes;
  for (auto& [index, stats] : load_episode_stats(root)) episodes.push_back(std::move(stats));
  return aggregate_stats(episodes);
}

std::vector<std::pair<int64_t, DatasetStats>> load_episode_stats(const fs::path& root) {
  const fs::path path = root / "meta" / "episodes_stats.jsonl";
  std::ifstream in(path);
  if (!in)
    throw IoError(
        fmt::format("{}: cannot open (v2.1 datasets keep per-episode statistics there)", path.string()));
  std::vector<std::pair<int64_t, DatasetStats>> episodes;
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    const std::string where = fmt::format("{}:{}", path.string(), number);
    json j;
    try {
      j = json::parse(line);
    } catch (const json::parse_error& e) {
      throw FormatError(fmt::format("{}: invalid JSON: {}", where, e.what()));
    }
    if (!j.contains("stats")) throw FormatError(where + ": 'stats' is missing");
    const int64_t index = j.contains("episode_index") && j.at("episode_index").is_number_integer()
                              ? j.at("episode_index").get<int64_t>()
                              : static_cast<int64_t>(episodes.size());
    episodes.emplace_back(index, parse_stats_object(j.at("stats"), where));
  }
  return episodes;
}

}  // namespace fluxvla::data::lerobot

namespace fluxvla::data::lerobot {

std::vector<std::pair<int64_t, DatasetStats>> load_episode_stats(const fs::path& root,
                                                                 const DatasetInfo& info) {
  if (info.version == FormatVersion::kV21) return load_episode_stats(root);
  std::vector<fs::path> files;
  const fs::path dir = root / "meta" / "episodes";
  if (fs::is_directory(dir)) {
    for (const auto& entry : fs::recursive_directory_iterator(dir)) {
      if (entry.is_regular_file() && entry.path().extension() == ".parquet") files.push_back(entry.path());
    }
  }
  std::sort(files.begin(), files.end());
  std::map<int64_t, DatasetStats> by_episode;
  for (const fs::path& file : files) {
    with_context(file.string(), [&] {
      const auto reader = io::parquet::ParquetReader::open(file.string());
      const io::parquet::ColumnData ep = reader->read_column("episode_index");
      std::vector<int64_t> episodes(ep.num_rows);
      for (int64_t r = 0; r < ep.num_rows; ++r) {
        episodes[r] = static_cast<int64_t>(ep.values.value_as_double(r));
        by_episode[episodes[r]];
      }
      const std::vector<std::string> names = reader->column_names();
      for (size_t leaf = 0; leaf < names.size(); ++leaf) {
        // "stats/<feature>/<stat>" plus ".list.element" per list level; feature keys contain dots.
        const std::string& name = names[leaf];
        if (name.rfind("stats/", 0) != 0) continue;
        const size_t slash = name.rfind('/');
        if (slash <= 6) continue;
        const std::string feature = name.substr(6, slash - 6);
        const std::string stat = name.substr(slash + 1, name.find('.', slash) - slash - 1);
        const io::parquet::ColumnData c = reader->read_column(static_cast<int>(leaf));
        if (c.is_byte_array) throw FormatError(fmt::format("column '{}' is not numeric", name));
        for (int64_t r = 0; r < c.num_rows; ++r) {
          // Row r's values: follow the offsets of each list level down to the value slots.
          int64_t begin = r, end = r + 1;
          Shape shape;
          bool null_row = false;
          for (size_t level = 0; level < c.list_offsets.size(); ++level) {
            if (level < c.list_validity.size() && c.list_validity[level] && begin < end &&
                !c.list_validity[level]->span<bool>()[begin]) {
              null_row = level == 0;
            }
            const auto offs = c.list_offsets[level].span<int64_t>();
            if (begin < end) shape.push_back(offs[begin + 1] - offs[begin]);
            begin = offs[begin];
            end = offs[end];
          }
          if (null_row || begin == end) continue;
          FeatureStats& f = by_episode[episodes.at(r)][feature];
          std::vector<double> values;
          for (int64_t k = begin; k < end; ++k) values.push_back(c.values.value_as_double(k));
          if (stat != "count" && f.shape.empty()) f.shape = shape;
          f.values[stat] = std::move(values);
        }
      }
    });
  }
  std::vector<std::pair<int64_t, DatasetStats>> out;
  for (auto& [index, stats] : by_episode) {
    if (index >= 0 && index < info.total_episodes) out.emplace_back(index, std::move(stats));
  }
  return out;
}

}  // namespace fluxvla::data::lerobot
