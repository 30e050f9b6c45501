#include "fluxvla/models/linear.h"

#include <cmath>
#include <map>
#include <set>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/core/text.h"

namespace fluxvla::models {

void LoraOptions::validate() const {
  if (rank < 0) throw ConfigError(fmt::format("lora.rank: {} must be >= 0", rank));
  if (rank > 0 && targets.empty())
    throw ConfigError("lora.targets: rank > 0 needs at least one target layer");
  if (!std::isfinite(alpha)) throw ConfigError("lora.alpha: must be finite");
  if (!(dropout >= 0 && dropout < 1))
    throw ConfigError(fmt::format("lora.dropout: {} not in [0, 1)", dropout));
}

torch::Tensor LinearImpl::forward(const torch::Tensor& x) {
  torch::Tensor y = torch::nn::LinearImpl::forward(x);
  if (lora_A) {
    const torch::Tensor in =
        (lora_dropout_ > 0 && is_training()) ? torch::dropout(x, lora_dropout_, /*train=*/true) : x;
    y = y + lora_B->forward(lora_A->forward(in)) * lora_scale_;
  }
  return y;
}

void LinearImpl::enable_lora(int64_t rank, double alpha, double dropout) {
  if (rank < 1) throw InvalidArgument(fmt::format("LoRA rank {} must be >= 1", rank));
  if (lora_A) throw InvalidArgument("LoRA: the layer already has an adapter");
  const int64_t in = options.in_features(), out = options.out_features();
  lora_A = register_module("lora_A", torch::nn::Linear(torch::nn::LinearOptions(in, rank).bias(false)));
  lora_B = register_module("lora_B", torch::nn::Linear(torch::nn::LinearOptions(rank, out).bias(false)));
  {
    torch::NoGradGuard no_grad;
    lora_B->weight.zero_();
  }
  lora_A->to(weight.device(), weight.scalar_type());
  lora_B->to(weight.device(), weight.scalar_type());
  lora_scale_ = alpha / static_cast<double>(rank);
  lora_dropout_ = dropout;
  weight_was_trainable_ = weight.requires_grad();
  weight.set_requires_grad(false);
  if (bias.defined()) {
    bias_was_trainable_ = bias.requires_grad();
    bias.set_requires_grad(false);
  }
}

void LinearImpl::merge_lora() {
  if (!lora_A) return;
  {
    torch::NoGradGuard no_grad;
    const torch::Tensor delta =
        torch::matmul(lora_B->weight.to(torch::kFloat64), lora_A->weight.to(torch::kFloat64)) * lora_scale_;
    weight.copy_((weight.to(torch::kFloat64) + delta).to(weight.scalar_type()));
  }
  unregister_module("lora_A");
  unregister_module("lora_B");
  lora_A = nullptr;
  lora_B = nullptr;
  weight.set_requires_grad(weight_was_trainable_);
  if (bias.defined()) bias.set_requires_grad(bias_was_trainable_);
}

CategoryLinearImpl::CategoryLinearImpl(int64_t categories, int64_t in, int64_t out) {
  if (categories < 1 || in < 1 || out < 1) {
    throw InvalidArgument(
        fmt::format("CategoryLinear: categories {}, in {}, out {} must be >= 1", categories, in, out));
  }
  weight = register_parameter("weight", torch::randn({categories, in, out}) * 0.02);
  bias = register_parameter("bias", torch::zeros({categories, out}));
}

torch::Tensor CategoryLinearImpl::forward(const torch::Tensor& x, const torch::Tensor& categories) {
  const int64_t e = weight.size(0), in = weight.size(1), out = weight.size(2);
  if (x.dim() < 2 || x.size(-1) != in || categories.dim() != 1 || categories.size(0) != x.size(0)) {
    throw InvalidArgument(
        fmt::format("CategoryLinear: x [{}] must be [B, ..., {}] with categories [B] (got [{}])",
                    fmt::join(x.sizes(), ", "), in, fmt::join(categories.sizes(), ", ")));
  }
  const torch::Tensor c = categories.to(torch::kLong);
  if (c.numel() > 0 && (c.min().item<int64_t>() < 0 || c.max().item<int64_t>() >= e)) {
    throw InvalidArgument(
        fmt::format("CategoryLinear: category {} outside [0, {})",
                    c.min().item<int64_t>() < 0 ? c.min().item<int64_t>() : c.max().item<int64_t>(), e));
  }
  const int64_t b = x.size(0);
  const torch::Tensor flat = x.reshape({b, -1, in});                    // [B, N, in]
  const torch::Tensor y = torch::bmm(flat, weight.index_select(0, c));  // [B, N, out]
  std::vector<int64_t> shape(x.sizes().begin(), x.sizes().end());
  shape.back() = out;
  return (y + bias.index_select(0, c).unsqueeze(1)).reshape(shape);
}

namespace {

bool is_plain_name(const std::string& target) {
  return target.find('.') == std::string::npos && target.find('*') == std::string::npos;
}

bool target_selects(const std::string& target, const std::string& module_name) {
  if (is_plain_name(target)) {
    const size_t dot = module_name.rfind('.');
    return module_name.compare(dot == std::string::npos ? 0 : dot + 1, std::string::npos, target) == 0;
  }
  return match_name_pattern(target, module_name);
}

}  // namespace

std::vector<std::string> apply_lora(torch::nn::Module& root, const LoraOptions& options) {
  options.validate();
  if (!options.enabled()) return {};
  std::vector<std::string> linear_names, adapted;
  std::vector<std::pair<std::string, LinearImpl*>> selected;
  std::set<std::string> used_targets;
  for (const auto& item : root.named_modules("", /*include_self=*/false)) {
    auto* linear = dynamic_cast<LinearImpl*>(item.value().get());
    for (const std::string& t : options.targets) {
      if (!target_selects(t, item.key())) continue;
      if (linear == nullptr) {
        const std::string& n = item.key();
        const bool adapter = n.size() > 7 && (n.compare(n.size() - 7, 7, ".lora_A") == 0 ||
                                              n.compare(n.size() - 7, 7, ".lora_B") == 0);
        // A wildcard pattern may sweep over containers and activations; a name must be a layer.
        if (adapter || t.find('*') != std::string::npos) continue;
        throw ConfigError(fmt::format("lora.targets: '{}' selects '{}', which is not a linear layer ({})", t,
                                      item.key(), item.value()->name()));
      }
      used_targets.insert(t);
      selected.emplace_back(item.key(), linear);
      break;
    }
    if (linear != nullptr) linear_names.push_back(item.key());
  }
  for (const std::string& t : options.targets) {
    if (used_targets.count(t) != 0) continue;
    std::vector<std::string> leaf;
    for (const auto& n : linear_names)
      leaf.push_back(n.substr(n.rfind('.') == std::string::npos ? 0 : n.rfind('.') + 1));
    std::vector<std::string> shown(linear_names.begin(),
                                   linear_names.begin() + std::min<size_t>(linear_names.size(), 12));
    throw ConfigError(fmt::format("lora.targets: '{}' selects no linear layer{} (linear layers: {}{})", t,
                                  did_you_mean(t, leaf), join(shown),
                                  linear_names.size() > 12 ? ", ..." : ""));
  }
  for (auto& [name, linear] : selected) {
    linear->enable_lora(options.rank, options.alpha, options.dropout);
    adapted.push_back(name);
  }
  return adapted;
}

int64_t merge_lora(torch::nn::Module& root) {
  int64_t merged = 0;
  for (const auto& m : root.modules(/*include_self=*/true)) {
    if (auto* linear = dynamic_cast<LinearImpl*>(m.get()); linear != nullptr && linear->has_lora()) {
      linear->merge_lora();
      ++merged;
    }
  }
  return merged;
}

StateDict merge_lora_state_dict(const StateDict& state, double scale) {
  static const std::string kA = ".lora_A.weight", kB = ".lora_B.weight";
  auto ends_with = [](const std::string& s, const std::string& suffix) {
    return s.size() > suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
  };
  std::map<std::string, torch::Tensor> a, b;
  std::map<std::string, size_t> index;
  for (size_t i = 0; i < state.size(); ++i) {
    const auto& [name, t] = state[i];
    if (ends_with(name, kA)) {
      a[name.substr(0, name.size() - kA.size())] = t;
    } else if (ends_with(name, kB)) {
      b[name.substr(0, name.size() - kB.size())] = t;
    } else {
      index[name] = i;
    }
  }
  std::map<std::string, torch::Tensor> merged;
  for (const auto& [prefix, ta] : a) {
    auto ib = b.find(prefix);
    if (ib == b.end())
      throw InvalidArgument(fmt::format("LoRA merge: '{}{}' has no '{}{}'", prefix, kA, prefix, kB));
    auto iw = index.find(prefix + ".weight");
    if (iw == index.end())
      throw InvalidArgument(
          fmt::format("LoRA merge: adapter '{}' has no base tensor '{}.weight'", prefix, prefix));
    const torch::Tensor& w = state[iw->second].second;
    const torch::Tensor& tb = ib->second;
    if (ta.dim() != 2 || tb.dim() != 2 || w.dim() != 2 || tb.size(1) != ta.size(0) ||
        tb.size(0) != w.size(0) || ta.size(1) != w.size(1)) {
      throw InvalidArgument(fmt::format("LoRA merge: '{}': A [{}], B [{}] do not fit weight [{}]", prefix,
                                        fmt::join(ta.sizes(), ", "), fmt::join(tb.sizes(), ", "),
                                        fmt::join(w.sizes(), ", ")));
    }
    merged[prefix + ".weight"] =
        (w.to(torch::kFloat64) + torch::matmul(tb.to(torch::kFloat64), ta.to(torch::kFloat64)) * scale)
            .to(w.scalar_type());
  }
  for (const auto& [prefix, _] : b) {
    if (a.count(prefix) == 0)
      throw InvalidArgument(fmt::format("LoRA merge: '{}{}' has no '{}{}'", prefix, kB, prefix, kA));
  }
  StateDict out;
  for (const auto& [name, t] : state) {
    if (ends_with(name, kA) || ends_with(name, kB)) continue;
    auto it = merged.find(name);
    out.emplace_back(name, it != merged.end() ? it->second : t);
  }
  return out;
}

}  // namespace fluxvla::models
