#include "fluxvla/core/registry.h"

#include <algorithm>

namespace fluxvla {
namespace {

struct StandardCategory {
  const char* name;
  const char* owner;
  const char* doc;
};

// DESIGN.md section 4. Sorted by name.
constexpr StandardCategory kStandardCategories[] = {
    {"Collator", "data", "Stacks samples into a batch (which keys stack, which stay lists)."},
    {"Dataset", "data", "A source of samples: LeRobot v2.1/v3.0, concatenations, groups."},
    {"Evaluator", "eval", "Closed-loop evaluation protocol over tasks and episodes."},
    {"Head", "models", "Action head: flow matching, diffusion transformer, regression, tokens."},
    {"InferenceRunner", "runtime", "Control loop: observation assembly, chunk scheduling, RTC."},
    {"LanguageBackbone", "models", "Language model trunk (Gemma, Llama, Qwen2 style)."},
    {"Operator", "runtime", "Hardware or simulator I/O: sensor sync and command transport."},
    {"Optimizer", "train", "Parameter update rule (AdamW, SGD)."},
    {"PostProcessor", "runtime", "Trajectory post-processing (joint MPC, jerk-limited filter)."},
    {"Projector", "models", "Maps backbone features to the policy width."},
    {"Scheduler", "train", "Learning-rate schedule."},
    {"Task", "sim", "Simulation task: scene, reset distribution, success check."},
    {"Tokenizer", "data", "Text and action tokenizers."},
    {"TrainRunner", "train", "Training lifecycle: setup, loop, checkpoints, artifact."},
    {"Transform", "data", "One step of the ordered sample pipeline."},
    {"VLA", "models", "A complete vision-language-action policy."},
    {"VLM", "models", "Integrated vision-language model."},
    {"VisionBackbone", "models", "Image encoder (ViT / SigLIP / ResNet style)."},
};

std::string display(const std::string& path) { return path.empty() ? "<root>" : path; }

}  // namespace

Registry::Registry() {
  for (const auto& c : kStandardCategories) {
    Category cat;
    cat.info.name = c.name;
    cat.info.doc = c.doc;
    cat.info.owner = c.owner;
    categories_.emplace(c.name, std::move(cat));
  }
}

void Registry::declare_category_impl(std::string name, std::type_index base, std::string doc,
                                     std::string owner) {
  auto it = categories_.find(name);
  if (it == categories_.end()) {
    Category cat;
    cat.info.name = name;
    it = categories_.emplace(name, std::move(cat)).first;
  }
  Category& cat = it->second;
  if (cat.base && *cat.base != base) {
    throw Error(fmt::format("registry category '{}' is already declared with another base class", name));
  }
  cat.base = base;
  cat.info.declared = true;
  if (!doc.empty()) cat.info.doc = std::move(doc);
  if (!owner.empty()) cat.info.owner = std::move(owner);
}

Registry::Category& Registry::category_for_add(std::string_view name, std::type_index base,
                                               const std::string& type_name) {
  auto it = categories_.find(name);
  if (it == categories_.end() || !it->second.base) {
    throw Error(
        fmt::format("registering {} '{}': category '{}' is not declared (call declare_category first)", name,
                    type_name, name));
  }
  if (*it->second.base != base) {
    throw Error(
        fmt::format("registering {} '{}': wrong base class for category '{}'", name, type_name, name));
  }
  if (it->second.entries.count(type_name)) {
    throw Error(fmt::format("registering {} '{}': the name is already registered", name, type_name));
  }
  return it->second;
}

const CategoryInfo& Registry::category(std::string_view name) const {
  auto it = categories_.find(name);
  if (it == categories_.end()) {
    std::vector<std::string> names;
    for (const auto& [n, c] : categories_) names.push_back(n);
    std::string message = fmt::format("unknown registry category '{}'", name);
    if (auto hint = closest_match(name, names)) message += fmt::format("; did you mean '{}'?", *hint);
    throw ConfigError(message + "; categories: " + join(names));
  }
  return it->second.info;
}

const TypeInfo& Registry::type(std::string_view category_name, std::string_view name) const {
  const CategoryInfo& info = category(category_name);
  const Category& cat = categories_.find(info.name)->second;
  auto it = cat.entries.find(name);
  if (it == cat.entries.end()) {
    std::string message = fmt::format("unknown {} type '{}'", info.name, name);
    if (auto hint = closest_match(name, info.types)) message += fmt::format("; did you mean '{}'?", *hint);
    message += info.types.empty() ? fmt::format("; no {} types are registered in this build", info.name)
                                  : fmt::format("; registered {} types: {}", info.name, join(info.types));
    throw ConfigError(message);
  }
  return it->second.info;
}

std::vector<CategoryInfo> Registry::categories() const {
  std::vector<CategoryInfo> out;
  for (const auto& [name, cat] : categories_) out.push_back(cat.info);
  return out;
}

const Registry::Entry& Registry::entry_for(std::string_view category_name, const ConfigValue& config,
                                           const std::string& path, std::string* type_name) const {
  const CategoryInfo& info = category(category_name);
  const Category& cat = categories_.find(info.name)->second;
  const std::string where =
      config.origin().to_string().empty() ? "" : " (" + config.origin().to_string() + ")";
  if (!config.is_map()) {
    throw ConfigError(fmt::format("{}: expected a {} block (a map with `type:`), got {} {}{}", display(path),
                                  info.name, config.kind_name(), config.describe(), where));
  }
  const ConfigValue* type = config.find("type");
  if (type == nullptr) {
    std::string message = fmt::format("{}: missing `type` for a {}", display(path), info.name);
    message += info.types.empty() ? "; none are registered in this build"
                                  : fmt::format("; registered {} types: {}", info.name, join(info.types));
    throw ConfigError(message + where);
  }
  if (!type->is_string()) {
    throw ConfigError(fmt::format("{}: expected a type name string, got {}{}", join_path(path, "type"),
                                  type->describe(), where));
  }
  auto it = cat.entries.find(type->as_string());
  if (it == cat.entries.end()) {
    try {
      this->type(info.name, type->as_string());
    } catch (const ConfigError& e) {
      const std::string origin = type->origin().to_string();
      throw ConfigError(fmt::format("{}: {}{}", join_path(path, "type"), e.message(),
                                    origin.empty() ? "" : " (" + origin + ")"));
    }
  }
  *type_name = type->as_string();
  return it->second;
}

ConfigValue Registry::resolve(std::string_view category_name, const ConfigValue& config,
                              const std::string& path) const {
  std::string type_name;
  const Entry& entry = entry_for(category_name, config, path, &type_name);
  ConfigValue options = entry.resolve_options(*this, config, path);
  ConfigValue out = ConfigValue::map();
  out.set("type", ConfigValue::string(type_name));
  for (auto& [k, v] : options.as_map()) out.set(k, std::move(v));
  out.set_origin(config.origin());
  return out;
}

}  // namespace fluxvla
