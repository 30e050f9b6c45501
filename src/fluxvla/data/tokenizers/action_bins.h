// ActionBinTokenizer: OpenVLA / RT-2 style discretization of normalized actions into the last
// num_bins ids of a text vocabulary (not a text Tokenizer; the autoregressive-action models and
// their transforms hold one next to the text tokenizer).
//
// Formula, convention kOpenVla (the default; exactly prismatic/vla/action_tokenizer.py of OpenVLA,
// `bins = np.linspace(min, max, N)`, `np.digitize`, `vocab_size - digitized`):
//   N = num_bins, V = vocab_size, step = (max - min) / (N - 1)
//   edges e_i = i * step + min for i in [0, N-2], e_{N-1} = max        (N edges, float64)
//   x' = clip(x, min, max)
//   bin(x) = #{i : e_i <= x'} - 1                                        in [0, N-1]
//   id(x) = V - 1 - bin(x)                                               in [V-N, V-1]
//   decode(id) = (e_k + e_{k+1}) / 2 with k = min(V - 1 - id, N - 2)
// So there are N - 1 intervals of width step plus a top bin N-1 that only x' == max reaches; it
// decodes to the centre of the last interval (OpenVLA clips the index the same way). The
// worst-case round-trip error is step / 2 (step / 2 + 0 at x' == max).
//
// Convention kUniform: N equal intervals of width (max - min) / N (edges linspace(min, max, N + 1));
// bin(x) = min(floor((x' - min) / width), N - 1) via the same edge search; decode returns the
// centre of the bin. Same id mapping. Use it for models trained with it, never for OpenVLA weights.
//
// Non-finite actions throw InvalidArgument naming the index. decode() of an id outside
// [V-N, V-1] throws InvalidArgument (is_action_token() tells beforehand).
// Thread-safety: immutable after construction; all methods are const and allocation-free except
// the vector-returning conveniences.
#pragma once

#include <cstdint>
#include <span>
#include <string_view>
#include <utility>
#include <vector>

#include "fluxvla/core/options.h"

namespace fluxvla::data {

enum class ActionBinConvention { kOpenVla, kUniform };

}  // namespace fluxvla::data

namespace fluxvla {
template <>
struct EnumTraits<data::ActionBinConvention> {
  static std::vector<std::pair<data::ActionBinConvention, std::string_view>> names() {
    return {{data::ActionBinConvention::kOpenVla, "openvla"},
            {data::ActionBinConvention::kUniform, "uniform"}};
  }
};
}  // namespace fluxvla

namespace fluxvla::data {

struct ActionBinOptions {
  int64_t num_bins = 256;
  double min_action = -1.0;
  double max_action = 1.0;
  ActionBinConvention convention = ActionBinConvention::kOpenVla;

  template <class V>
  void visit(V& v) {
    v.field("num_bins", &num_bins, "Number of action tokens (the last num_bins ids of the vocabulary).");
    v.field("min_action", &min_action, "Lower clip bound of the normalized action.");
    v.field("max_action", &max_action, "Upper clip bound of the normalized action.");
    v.field("convention", &convention,
            "openvla: N edges linspace(min, max, N), as OpenVLA; uniform: N equal-width bins.");
  }
  // Throws ConfigError: num_bins >= 2, min_action < max_action, both finite.
  void validate() const;
};

class ActionBinTokenizer {
 public:
  // Throws ConfigError for invalid options or vocab_size < num_bins.
  ActionBinTokenizer(ActionBinOptions options, int64_t vocab_size);

  int64_t num_bins() const { return options_.num_bins; }
  int64_t vocab_size() const { return vocab_size_; }
  // The first (lowest) action token id, V - N.
  int64_t first_token_id() const { return vocab_size_ - options_.num_bins; }
  bool is_action_token(int64_t id) const { return id >= first_token_id() && id < vocab_size_; }

  // bin(x) in [0, N-1] after clipping; throws InvalidArgument for NaN / inf.
  int64_t bin(double x) const;
  int64_t token(double x) const { return vocab_size_ - 1 - bin(x); }
  // The continuous value (bin centre) of an action token; throws InvalidArgument for non-action ids.
  double value(int64_t id) const;

  // Element-wise over a flat [num_values] float32 array (e.g. an [H, D_a] chunk, row-major).
  // `ids` / `values` must have the same length as the input (InvalidArgument otherwise).
  void encode(std::span<const float> actions, std::span<int64_t> ids) const;
  void decode(std::span<const int64_t> ids, std::span<float> values) const;
  std::vector<int64_t> encode(std::span<const float> actions) const;
  std::vector<float> decode(std::span<const int64_t> ids) const;

  // Bin edges (N for kOpenVla, N + 1 for kUniform) and decode values per bin (N entries).
  const std::vector<double>& edges() const { return edges_; }
  const std::vector<double>& bin_values() const { return values_; }

 private:
  ActionBinOptions options_;
  int64_t vocab_size_;
  std::vector<double> edges_;
  std::vector<double> values_;
};

}  // namespace fluxvla::data
