#include "fluxvla/data/pipeline/source.h"

#include <algorithm>
#include <atomic>
#include <numeric>
#include <set>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/core/rng.h"
#include "fluxvla/core/text.h"

namespace fluxvla::data {

namespace {

// Rows x dim view of a stacked numeric column ([N] or [N, ...]).
int64_t row_width(const Array& a) { return a.ndim() <= 1 ? 1 : a.numel() / a.dim(0); }

bool is_numeric_feature(const lerobot::DatasetInfo& info, const std::string& key) {
  return info.has_feature(key) && info.feature(key).numeric_dtype().has_value();
}

}  // namespace

size_t allocate_worker_id() {
  static std::atomic<size_t> next{1};
  return next.fetch_add(1);
}

// ---- statistics --------------------------------------------------------------------------------

void StatisticsAccumulator::add(const std::string& group, const std::string& key, const Array& values,
                                int64_t rows, int64_t dim) {
  if (rows * dim != values.numel()) {
    throw InvalidArgument(
        fmt::format("statistics of '{}': {} values for {} rows of {}", key, values.numel(), rows, dim));
  }
  Column& c = columns_[{group, key}];
  if (c.rows > 0 && c.dim != dim) {
    throw InvalidArgument(
        fmt::format("statistics of '{}' in group '{}': dimension {} differs from {} seen before "
                    "(datasets sharing a normalization group must agree)",
                    key, group, dim, c.dim));
  }
  c.dim = dim;
  c.rows += rows;
  c.values.reserve(c.values.size() + static_cast<size_t>(values.numel()));
  for (int64_t i = 0; i < values.numel(); ++i)
    c.values.push_back(static_cast<float>(values.value_as_double(i)));
}

NormalizationStats StatisticsAccumulator::finish() const {
  NormalizationStats out;
  for (const auto& [id, c] : columns_) {
    std::vector<double> v(c.values.begin(), c.values.end());
    out.set(id.first, id.second, compute_key_stats(v, c.rows, c.dim));
  }
  return out;
}

NormalizationStats compute_statistics(SampleSource& source) {
  StatisticsAccumulator acc;
  source.accumulate_statistics(&acc);
  return acc.finish();
}

NormalizationStats metadata_statistics(SampleSource& source) {
  std::vector<std::pair<std::string, lerobot::DatasetStats>> parts;
  source.collect_metadata_statistics(&parts);
  std::map<std::string, std::vector<lerobot::DatasetStats>> by_group;
  for (auto& [group, stats] : parts) by_group[group].push_back(std::move(stats));
  NormalizationStats out;
  for (const auto& [group, list] : by_group) {
    out.add_lerobot(group, list.size() == 1 ? list[0] : lerobot::aggregate_stats(list));
  }
  return out;
}

// ---- LeRobotSource -----------------------------------------------------------------------------

void LeRobotSourceOptions::validate() const {
  if (action_horizon < 0)
    throw ConfigError(fmt::format("action_horizon: must be >= 0, got {}", action_horizon));
  if (tolerance_s <= 0) throw ConfigError(fmt::format("tolerance_s: must be > 0, got {}", tolerance_s));
  if (max_cached_episodes < 0) throw ConfigError("max_cached_episodes: must be >= 0 (0: automatic)");
  if (action_horizon > 0 && delta_timestamps.count(action_key) != 0) {
    throw ConfigError(
        fmt::format("delta_timestamps.{}: the action window is set by action_horizon; give one or "
                    "the other",
                    action_key));
  }
  if (stats_group.empty()) throw ConfigError("stats_group: must not be empty");
}

std::unique_ptr<lerobot::LeRobotDataset> LeRobotSource::open_reader() const {
  lerobot::LeRobotDatasetOptions o;
  o.tolerance_s = options_.tolerance_s;
  o.expected_version = options_.expected_version;
  o.max_cached_episodes = static_cast<size_t>(options_.max_cached_episodes);
  return lerobot::LeRobotDataset::open(options_.root, o);
}

LeRobotSource::LeRobotSource(Options options) : options_(std::move(options)) {
  metadata_ = open_reader();
  const lerobot::LeRobotDataset& ds = *metadata_;
  const lerobot::DatasetInfo& info = ds.info();
  windows_ = windows_from_delta_timestamps(options_.delta_timestamps, info.fps, options_.tolerance_s);
  if (options_.action_horizon > 0) {
    WindowSpec action{options_.action_key, {}};
    for (int64_t i = 0; i < options_.action_horizon; ++i)
      action.offsets.push_back(options_.action_anchor_offset + i);
    windows_.push_back(std::move(action));
  }
  auto check_key = [&](const std::string& key, const std::string& option) {
    if (!info.has_feature(key)) {
      std::vector<std::string> names;
      for (const auto& f : info.features) names.push_back(f.key);
      throw ConfigError(fmt::format("{}: dataset {} has no feature '{}'{}", option, options_.root, key,
                                    did_you_mean(key, names)));
    }
  };
  for (const WindowSpec& w : windows_) {
    check_key(w.key, w.key == options_.action_key && options_.action_horizon > 0
                         ? "action_key"
                         : "delta_timestamps." + w.key);
  }
  for (size_t i = 0; i < options_.keys.size(); ++i) check_key(options_.keys[i], fmt::format("keys[{}]", i));

  std::vector<int64_t> episodes = options_.episodes;
  if (episodes.empty()) {
    for (const auto& e : ds.index().episodes()) episodes.push_back(e.episode_index);
  }
  std::set<int64_t> seen;
  for (size_t i = 0; i < episodes.size(); ++i) {
    if (!seen.insert(episodes[i]).second)
      throw ConfigError(fmt::format("episodes[{}]: {} listed twice", i, episodes[i]));
    const lerobot::Episode& e =
        with_context(fmt::format("episodes[{}]", i),
                     [&]() -> const lerobot::Episode& { return ds.index().episode(episodes[i]); });
    for (int64_t f = 0; f < e.length; ++f) anchors_.emplace_back(e.episode_index, f);
  }
  if (anchors_.empty())
    throw ConfigError(fmt::format("root: dataset {} has no frames to sample", options_.root));
}

void LeRobotSource::release_worker(size_t worker) {
  std::lock_guard<std::mutex> lock(readers_mutex_);
  readers_.erase(worker);
}

std::shared_ptr<lerobot::LeRobotDataset> LeRobotSource::reader(size_t worker) {
  {
    std::lock_guard<std::mutex> lock(readers_mutex_);
    auto it = readers_.find(worker);
    if (it != readers_.end()) return it->second;
  }
  std::shared_ptr<lerobot::LeRobotDataset> fresh = open_reader();  // outside the lock: reads metadata files
  std::lock_guard<std::mutex> lock(readers_mutex_);
  return readers_.emplace(worker, std::move(fresh)).first->second;
}

std::vector<std::string> LeRobotSource::numeric_keys() const {
  const lerobot::DatasetInfo& info = metadata_->info();
  std::vector<std::string> out;
  for (const WindowSpec& w : windows_) {
    if (is_numeric_feature(info, w.key)) out.push_back(w.key);
  }
  for (const std::string& k : options_.keys) {
    if (is_numeric_feature(info, k) && std::find(out.begin(), out.end(), k) == out.end()) out.push_back(k);
  }
  return out;
}

Sample LeRobotSource::get(const SampleRequest& request) {
  if (request.index < 0 || request.index >= size()) {
    throw InvalidArgument(
        fmt::format("dataset {}: sample {} out of range [0, {})", options_.root, request.index, size()));
  }
  const std::shared_ptr<lerobot::LeRobotDataset> reader_ptr = reader(request.worker);
  lerobot::LeRobotDataset& ds = *reader_ptr;
  const auto [episode_index, anchor] = anchors_[static_cast<size_t>(request.index)];
  const int64_t length = ds.index().episode(episode_index).length;

  std::vector<std::string> anchor_keys = {"task", "episode_index", "frame_index", "index", "timestamp"};
  for (const std::string& k : options_.keys) {
    if (std::find(anchor_keys.begin(), anchor_keys.end(), k) == anchor_keys.end()) anchor_keys.push_back(k);
  }
  Sample out = ds.frame(episode_index, anchor, anchor_keys);
  for (const WindowSpec& w : windows_) {
    const WindowFrames frames = window_frames(anchor, length, w.offsets);
    Sample window = ds.frames(episode_index, frames.frames, {w.key});
    out.set(w.key, window.array(w.key));
    out.set(w.key + "_is_pad",
            Array::from_bools(frames.is_pad, {static_cast<int64_t>(frames.is_pad.size())}));
  }
  out.set("source", options_.stats_group);
  return out;
}

void LeRobotSource::accumulate_statistics(StatisticsAccumulator* acc) {
  // A private reader: statistics may be computed while loaders run.
  const std::unique_ptr<lerobot::LeRobotDataset> own = open_reader();
  lerobot::LeRobotDataset& ds = *own;
  const std::vector<std::string> keys = numeric_keys();
  if (keys.empty()) return;
  std::set<int64_t> episodes;
  for (const auto& a : anchors_) episodes.insert(a.first);
  for (const int64_t ep : episodes) {
    std::vector<int64_t> all(static_cast<size_t>(ds.index().episode(ep).length));
    std::iota(all.begin(), all.end(), 0);
    const Sample rows = ds.frames(ep, all, keys);
    for (const std::string& key : keys) {
      const Array& a = rows.array(key);
      acc->add(options_.stats_group, key, a, a.dim(0), row_width(a));
    }
  }
}

void LeRobotSource::collect_metadata_statistics(
    std::vector<std::pair<std::string, lerobot::DatasetStats>>* out) {
  const lerobot::DatasetStats& all = metadata_->stats();
  lerobot::DatasetStats wanted;
  for (const std::string& key : numeric_keys()) {
    auto it = all.find(key);
    if (it == all.end()) {
      throw FormatError(
          fmt::format("dataset {}: the stored statistics have no entry for '{}' (compute them with "
                      "stats: {{source: compute}})",
                      options_.root, key));
    }
    wanted.emplace(key, it->second);
  }
  if (!options_.episodes.empty()) {
    // Stored statistics cover the whole dataset; a subset's statistics differ. Say so rather
    // than silently using them.
    throw ConfigError(
        fmt::format("dataset {}: metadata statistics cover all episodes, but `episodes` selects a "
                    "subset; use stats: {{source: compute}}",
                    options_.root));
  }
  out->emplace_back(options_.stats_group, std::move(wanted));
}

// ---- ConcatDatasets ----------------------------------------------------------------------------

namespace {

// Both combinators report one fps for all their samples (windows and chunk timing use it), so
// children recorded at different rates are a configuration error, not something to average.
void require_same_fps(const std::vector<std::unique_ptr<SampleSource>>& children) {
  const double fps0 = children.front()->fps();
  for (size_t i = 1; i < children.size(); ++i) {
    if (children[i]->fps() != fps0) {
      throw ConfigError(
          fmt::format("datasets[{}]: fps {} differs from datasets[0]'s {}", i, children[i]->fps(), fps0));
    }
  }
}

}  // namespace

ConcatDatasets::ConcatDatasets(Options options, const BuildContext& ctx) {
  if (options.datasets.empty()) throw ConfigError("datasets: at least one dataset is required");
  offsets_.push_back(0);
  for (const auto& child : options.datasets) {
    children_.push_back(ctx.registry.build(child));
    offsets_.push_back(offsets_.back() + children_.back()->size());
  }
  require_same_fps(children_);
}

Sample ConcatDatasets::get(const SampleRequest& request) {
  if (request.index < 0 || request.index >= size()) {
    throw InvalidArgument(
        fmt::format("ConcatDatasets: sample {} out of range [0, {})", request.index, size()));
  }
  const auto it = std::upper_bound(offsets_.begin(), offsets_.end(), request.index);
  const size_t child = static_cast<size_t>(it - offsets_.begin() - 1);
  SampleRequest local = request;
  local.index = request.index - offsets_[child];
  return children_[child]->get(local);
}

void ConcatDatasets::release_worker(size_t worker) {
  for (auto& c : children_) c->release_worker(worker);
}

std::vector<std::string> ConcatDatasets::groups() const {
  std::set<std::string> all;
  for (const auto& c : children_) {
    for (auto& g : c->groups()) all.insert(g);
  }
  return {all.begin(), all.end()};
}

void ConcatDatasets::accumulate_statistics(StatisticsAccumulator* acc) {
  for (auto& c : children_) c->accumulate_statistics(acc);
}

void ConcatDatasets::collect_metadata_statistics(
    std::vector<std::pair<std::string, lerobot::DatasetStats>>* out) {
  for (auto& c : children_) c->collect_metadata_statistics(out);
}

double ConcatDatasets::fps() const { return children_.front()->fps(); }

// ---- BalancedDatasets --------------------------------------------------------------------------

void BalancedDatasetsOptions::validate() const {
  if (!weights.empty() && weights.size() != datasets.size()) {
    throw ConfigError(fmt::format("weights: {} weights for {} datasets", weights.size(), datasets.size()));
  }
  for (size_t i = 0; i < weights.size(); ++i) {
    if (!(weights[i] >= 0))
      throw ConfigError(fmt::format("weights[{}]: must be >= 0, got {}", i, weights[i]));
  }
  if (!weights.empty() && std::accumulate(weights.begin(), weights.end(), 0.0) <= 0) {
    throw ConfigError("weights: at least one weight must be > 0");
  }
  if (epoch_length < 0) throw ConfigError("epoch_length: must be >= 0");
}

BalancedDatasets::BalancedDatasets(Options options, const BuildContext& ctx) : options_(std::move(options)) {
  if (options_.datasets.empty()) throw ConfigError("datasets: at least one dataset is required");
  int64_t total = 0;
  for (const auto& child : options_.datasets) {
    children_.push_back(ctx.registry.build(child));
    total += children_.back()->size();
  }
  require_same_fps(children_);
  if (options_.weights.empty()) options_.weights.assign(children_.size(), 1.0);
  epoch_length_ = options_.epoch_length > 0 ? options_.epoch_length : total;
}

const BalancedDatasets::EpochPlan& BalancedDatasets::plan(int64_t epoch) {
  // Caller holds plan_mutex_.
  if (plan_epoch_ == epoch && plan_) return *plan_;
  auto p = std::make_shared<EpochPlan>();
  Rng rng = Rng(options_.seed).fork(static_cast<uint64_t>(epoch));
  const double total_weight = std::accumulate(options_.weights.begin(), options_.weights.end(), 0.0);
  // Per child a permutation, consumed in order and reshuffled when exhausted.
  std::vector<std::vector<int64_t>> perms(children_.size());
  std::vector<size_t> cursor(children_.size(), 0);
  std::vector<uint64_t> reshuffles(children_.size(), 0);
  auto reshuffle = [&](size_t c) {
    auto& perm = perms[c];
    perm.resize(static_cast<size_t>(children_[c]->size()));
    std::iota(perm.begin(), perm.end(), 0);
    Rng r = Rng(options_.seed).fork(static_cast<uint64_t>(epoch)).fork(1 + c).fork(reshuffles[c]++);
    for (size_t i = perm.size(); i > 1; --i)
      std::swap(perm[i - 1], perm[static_cast<size_t>(r.uniform_int(0, i - 1))]);
    cursor[c] = 0;
  };
  for (size_t c = 0; c < children_.size(); ++c) reshuffle(c);
  p->child.resize(static_cast<size_t>(epoch_length_));
  p->local.resize(static_cast<size_t>(epoch_length_));
  for (int64_t i = 0; i < epoch_length_; ++i) {
    double u = rng.uniform() * total_weight;
    size_t c = 0;
    while (c + 1 < children_.size() && (u >= options_.weights[c] || options_.weights[c] == 0)) {
      u -= options_.weights[c];
      ++c;
    }
    if (cursor[c] == perms[c].size()) reshuffle(c);
    p->child[static_cast<size_t>(i)] = static_cast<uint32_t>(c);
    p->local[static_cast<size_t>(i)] = perms[c][cursor[c]++];
  }
  plan_ = std::move(p);
  plan_epoch_ = epoch;
  return *plan_;
}

std::pair<size_t, int64_t> BalancedDatasets::locate(int64_t epoch, int64_t index) {
  if (index < 0 || index >= epoch_length_) {
    throw InvalidArgument(
        fmt::format("BalancedDatasets: sample {} out of range [0, {})", index, epoch_length_));
  }
  std::lock_guard<std::mutex> lock(plan_mutex_);
  const EpochPlan& p = plan(epoch);
  return {p.child[static_cast<size_t>(index)], p.local[static_cast<size_t>(index)]};
}

Sample BalancedDatasets::get(const SampleRequest& request) {
  const auto [child, local] = locate(request.epoch, request.index);
  SampleRequest r = request;
  r.index = local;
  return children_[child]->get(r);
}

void BalancedDatasets::release_worker(size_t worker) {
  for (auto& c : children_) c->release_worker(worker);
}

std::vector<std::string> BalancedDatasets::groups() const {
  std::set<std::string> all;
  for (const auto& c : children_) {
    for (auto& g : c->groups()) all.insert(g);
  }
  return {all.begin(), all.end()};
}

void BalancedDatasets::accumulate_statistics(StatisticsAccumulator* acc) {
  for (auto& c : children_) c->accumulate_statistics(acc);
}

void BalancedDatasets::collect_metadata_statistics(
    std::vector<std::pair<std::string, lerobot::DatasetStats>>* out) {
  for (auto& c : children_) c->collect_metadata_statistics(out);
}

double BalancedDatasets::fps() const { return children_.front()->fps(); }

void register_sources(Registry& registry) {
  registry.declare_category<SampleSource>(
      "Where raw samples come from: datasets with episode-aware windows, concatenated or balanced.", "data");
  registry.add<SampleSource, BalancedDatasets>(
      "BalancedDatasets",
      "A virtual epoch drawn from child datasets with sampling weights (reshuffled per epoch).");
  registry.add<SampleSource, ConcatDatasets>("ConcatDatasets",
                                             "Child datasets one after the other; statistics shared within "
                                             "each stats_group, separate across groups.");
  registry.add<SampleSource, LeRobotSource>("LeRobotDataset",
                                            "A LeRobot v2.1 / v3.0 dataset: windowed keys by "
                                            "delta_timestamps, action chunk of action_horizon frames, "
                                            "task and provenance.");
}

}  // namespace fluxvla::data
