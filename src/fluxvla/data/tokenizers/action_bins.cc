#include "fluxvla/data/tokenizers/action_bins.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "fluxvla/core/error.h"

namespace fluxvla::data {
namespace {

// numpy.linspace(start, stop, num) as numpy computes it (i * step + start, last = stop), so the
// edges and therefore the bins are bit-identical with OpenVLA's.
std::vector<double> linspace(double start, double stop, int64_t num) {
  std::vector<double> y(static_cast<size_t>(num));
  const double step = (stop - start) / static_cast<double>(num - 1);
  for (int64_t i = 0; i < num; ++i) y[i] = static_cast<double>(i) * step + start;
  y.back() = stop;
  return y;
}

}  // namespace

void ActionBinOptions::validate() const {
  if (num_bins < 2) throw ConfigError(fmt::format("num_bins = {}: must be >= 2", num_bins));
  if (!std::isfinite(min_action) || !std::isfinite(max_action) || !(min_action < max_action)) {
    throw ConfigError(
        fmt::format("min_action = {}, max_action = {}: must be finite with min_action < max_action",
                    min_action, max_action));
  }
}

ActionBinTokenizer::ActionBinTokenizer(ActionBinOptions options, int64_t vocab_size)
    : options_(options), vocab_size_(vocab_size) {
  options_.validate();
  if (vocab_size_ < options_.num_bins) {
    throw ConfigError(
        fmt::format("vocab_size = {}: must be >= num_bins = {}", vocab_size_, options_.num_bins));
  }
  const int64_t n = options_.num_bins;
  if (options_.convention == ActionBinConvention::kOpenVla) {
    edges_ = linspace(options_.min_action, options_.max_action, n);
    values_.resize(n);
    for (int64_t k = 0; k < n; ++k) {
      const int64_t c = std::min(k, n - 2);  // the top bin decodes like the last interval
      values_[k] = (edges_[c] + edges_[c + 1]) / 2.0;
    }
  } else {
    edges_ = linspace(options_.min_action, options_.max_action, n + 1);
    values_.resize(n);
    for (int64_t k = 0; k < n; ++k) values_[k] = (edges_[k] + edges_[k + 1]) / 2.0;
  }
}

int64_t ActionBinTokenizer::bin(double x) const {
  if (!std::isfinite(x)) throw InvalidArgument(fmt::format("action value {} is not finite", x));
  x = std::clamp(x, options_.min_action, options_.max_action);
  // #{edges <= x} - 1 (np.digitize, right=False), capped at the last bin for kUniform's top edge.
  const auto count = std::upper_bound(edges_.begin(), edges_.end(), x) - edges_.begin();
  return std::min<int64_t>(count - 1, options_.num_bins - 1);
}

double ActionBinTokenizer::value(int64_t id) const {
  if (!is_action_token(id)) {
    throw InvalidArgument(fmt::format("token id {} is not an action token (action ids are [{}, {}])", id,
                                      first_token_id(), vocab_size_ - 1));
  }
  return values_[vocab_size_ - 1 - id];
}

void ActionBinTokenizer::encode(std::span<const float> actions, std::span<int64_t> ids) const {
  if (ids.size() != actions.size()) {
    throw InvalidArgument(fmt::format("encode: {} actions but {} output ids", actions.size(), ids.size()));
  }
  for (size_t i = 0; i < actions.size(); ++i) {
    if (!std::isfinite(actions[i])) {
      throw InvalidArgument(fmt::format("action[{}] = {} is not finite", i, actions[i]));
    }
    ids[i] = token(actions[i]);
  }
}

void ActionBinTokenizer::decode(std::span<const int64_t> ids, std::span<float> values) const {
  if (ids.size() != values.size()) {
    throw InvalidArgument(fmt::format("decode: {} ids but {} output values", ids.size(), values.size()));
  }
  for (size_t i = 0; i < ids.size(); ++i) {
    if (!is_action_token(ids[i])) {
      throw InvalidArgument(fmt::format("ids[{}] = {} is not an action token (action ids are [{}, {}])", i,
                                        ids[i], first_token_id(), vocab_size_ - 1));
    }
    values[i] = static_cast<float>(values_[vocab_size_ - 1 - ids[i]]);
  }
}

std::vector<int64_t> ActionBinTokenizer::encode(std::span<const float> actions) const {
  std::vector<int64_t> ids(actions.size());
  encode(actions, ids);
  return ids;
}

std::vector<float> ActionBinTokenizer::decode(std::span<const int64_t> ids) const {
  std::vector<float> values(ids.size());
  decode(ids, values);
  return values;
}

}  // namespace fluxvla::data
