// PromptTemplate and Tokenize: the language side of a sample (`task` -> `prompt` ->
// `lang.tokens` / `lang.mask`).
#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/data/pipeline/transform.h"
#include "fluxvla/data/pipeline/transforms.h"
#include "fluxvla/data/tokenizers/tokenizer.h"

namespace fluxvla::data {

enum class PromptKind { kRawTask, kQuestion, kTaskState };

}  // namespace fluxvla::data

namespace fluxvla {
template <>
struct EnumTraits<data::PromptKind> {
  static std::vector<std::pair<data::PromptKind, std::string_view>> names() {
    return {{data::PromptKind::kRawTask, "raw_task"},
            {data::PromptKind::kQuestion, "question"},
            {data::PromptKind::kTaskState, "task_state"}};
  }
};
}  // namespace fluxvla

namespace fluxvla::data {

namespace {

struct PromptTemplateOptions {
  PromptKind template_kind = PromptKind::kRawTask;
  std::string task_key = "task";
  std::string state_key = "observation.state";
  std::string output_key = "prompt";
  int64_t state_bins = 256;
  template <class V>
  void visit(V& v) {
    v.field("template", &template_kind,
            "raw_task: the task text; question: \"In: What action should the robot take to <task>?\\nOut:\" "
            "(OpenVLA); task_state: \"Task: <task>, State: <bins>;\\nAction: \" (pi0.5, state discretized).");
    v.field("task_key", &task_key, "Key of the instruction.");
    v.field("state_key", &state_key, "Normalized state (in [-1, 1]) for task_state; its last row is used.");
    v.field("output_key", &output_key, "Key the prompt is written to.");
    v.field("state_bins", &state_bins, "Bins of the state discretization of task_state.");
  }
  void validate() const {
    if (state_bins < 2) throw ConfigError(fmt::format("state_bins: must be >= 2, got {}", state_bins));
  }
};

// question follows OpenVLA (task lower-cased). task_state follows openpi's pi0.5 prompt: the
// task stripped with '_' and '\n' turned into spaces; the last state row discretized as
// bin = clamp(floor((x + 1) / 2 * bins), 0, bins - 1), which equals numpy's
// digitize(x, linspace(-1, 1, bins + 1)[:-1]) - 1 for x >= -1 (numpy gives -1 below -1; we clamp).
class PromptTemplate final : public Transform {
 public:
  using Options = PromptTemplateOptions;
  PromptTemplate(Options o, const TransformEnv&) : o_(std::move(o)) {}
  void apply(Sample& sample, TransformContext&) const override {
    std::string task = sample.string(o_.task_key);
    switch (o_.template_kind) {
      case PromptKind::kRawTask: sample.set(o_.output_key, task); return;
      case PromptKind::kQuestion: {
        std::string t = task;
        std::transform(t.begin(), t.end(), t.begin(), [](unsigned char c) { return std::tolower(c); });
        sample.set(o_.output_key, fmt::format("In: What action should the robot take to {}?\nOut:", t));
        return;
      }
      case PromptKind::kTaskState: {
        std::string t = strip(task);
        std::replace(t.begin(), t.end(), '_', ' ');
        std::replace(t.begin(), t.end(), '\n', ' ');
        const Array state = sample.array(o_.state_key).to(DType::kFloat32);
        const int64_t d = state.ndim() == 0 ? 1 : state.dim(-1);
        const std::span<const float> s = state.span<float>();
        std::string bins;
        for (int64_t i = 0; i < d; ++i) {
          const double x = s[s.size() - static_cast<size_t>(d) + static_cast<size_t>(i)];
          const int64_t b = std::clamp<int64_t>(
              static_cast<int64_t>(std::floor((x + 1.0) * 0.5 * o_.state_bins)), 0, o_.state_bins - 1);
          if (i > 0) bins += ' ';
          bins += std::to_string(b);
        }
        sample.set(o_.output_key, fmt::format("Task: {}, State: {};\nAction: ", t, bins));
        return;
      }
    }
  }

 private:
  static std::string strip(const std::string& s) {
    const auto b = s.find_first_not_of(" \t\r\n");
    if (b == std::string::npos) return "";
    const auto e = s.find_last_not_of(" \t\r\n");
    return s.substr(b, e - b + 1);
  }
  Options o_;
};

struct TokenizeOptions {
  Component<Tokenizer> tokenizer;
  std::string text_key = "prompt";
  int64_t max_length = 48;
  bool add_bos = true;
  bool add_eos = false;
  bool truncate = true;
  std::optional<int64_t> pad_id;
  template <class V>
  void visit(V& v) {
    v.required("tokenizer", &tokenizer, "The tokenizer ({type: SentencePiece | ByteLevelBPE, ...}).");
    v.field("text_key", &text_key, "Key of the text to tokenize.");
    v.field("max_length", &max_length, "Output length L: shorter prompts are padded, longer ones truncated.");
    v.field("add_bos", &add_bos, "Prepend the tokenizer's BOS id (when it has one).");
    v.field("add_eos", &add_eos, "Append the tokenizer's EOS id (when it has one).");
    v.field("truncate", &truncate, "Cut prompts longer than max_length (false: error naming the prompt).");
    v.field("pad_id", &pad_id, "Padding id (default: the tokenizer's pad id, else 0).");
  }
  void validate() const {
    if (max_length <= 0) throw ConfigError(fmt::format("max_length: must be > 0, got {}", max_length));
  }
};

// lang.tokens int64 [L], lang.mask bool [L] (true for real tokens), left-aligned.
class Tokenize final : public Transform {
 public:
  using Options = TokenizeOptions;
  Tokenize(Options o, const BuildContext& ctx, const TransformEnv&)
      : o_(std::move(o)), tokenizer_(ctx.registry.build(o_.tokenizer)) {
    pad_ = o_.pad_id ? *o_.pad_id : tokenizer_->pad_id().value_or(0);
  }
  void apply(Sample& sample, TransformContext&) const override {
    const std::string& text = sample.string(o_.text_key);
    std::vector<int64_t> ids = tokenizer_->encode(text, o_.add_bos, o_.add_eos);
    const int64_t n = static_cast<int64_t>(ids.size());
    if (n > o_.max_length) {
      if (!o_.truncate) {
        throw InvalidArgument(fmt::format("'{}' has {} tokens, more than max_length = {}: \"{}\"",
                                          o_.text_key, n, o_.max_length, text));
      }
      ids.resize(static_cast<size_t>(o_.max_length));
    }
    const int64_t kept = static_cast<int64_t>(ids.size());
    std::vector<bool> mask(static_cast<size_t>(o_.max_length), false);
    std::fill(mask.begin(), mask.begin() + kept, true);
    ids.resize(static_cast<size_t>(o_.max_length), pad_);
    sample.set("lang.tokens", Array::from_vector(ids, {o_.max_length}));
    sample.set("lang.mask", Array::from_bools(mask, {o_.max_length}));
  }
  const Tokenizer* tokenizer() const override { return tokenizer_.get(); }

 private:
  Options o_;
  std::unique_ptr<Tokenizer> tokenizer_;
  int64_t pad_ = 0;
};

}  // namespace

void register_text_transforms(Registry& registry) {
  registry.add<Transform, PromptTemplate>(
      "PromptTemplate", "Builds the prompt from the task: raw, OpenVLA question, pi0.5 task+state.");
  registry.add<Transform, Tokenize>("Tokenize",
                                    "Tokenizes the prompt into lang.tokens / lang.mask of fixed length.");
}

}  // namespace fluxvla::data
