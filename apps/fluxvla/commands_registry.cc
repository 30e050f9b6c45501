// `fluxvla registry [CATEGORY [TYPE]] [--format text|markdown|json]`
#include <cstdio>
#include <nlohmann/json.hpp>

#include "commands.h"
#include "fluxvla/core/config_io.h"
#include "fluxvla/core/registry.h"
#include "modules.h"

namespace fluxvla::app {
namespace {

std::string default_text(const OptionSpec& o) {
  if (o.required) return "(required)";
  return to_flow_yaml(o.default_value);
}

nlohmann::ordered_json type_json(const TypeInfo& t) {
  nlohmann::ordered_json out;
  out["category"] = t.category;
  out["name"] = t.name;
  out["doc"] = t.doc;
  out["options"] = nlohmann::ordered_json::array();
  for (const auto& o : t.options) {
    out["options"].push_back(
        {{"name", o.name},
         {"type", o.type.to_string()},
         {"default", o.required ? nlohmann::ordered_json(nullptr) : to_json(o.default_value)},
         {"required", o.required},
         {"doc", o.doc}});
  }
  return out;
}

void print_type_text(const TypeInfo& t) {
  std::printf("%s %s\n  %s\n", t.category.c_str(), t.name.c_str(), t.doc.c_str());
  if (t.options.empty()) {
    std::printf("  (no options)\n");
    return;
  }
  for (const auto& o : t.options) {
    std::printf("  %-24s %-22s %-16s %s\n", o.name.c_str(), o.type.to_string().c_str(),
                default_text(o).c_str(), o.doc.c_str());
  }
}

void print_type_markdown(const TypeInfo& t) {
  std::printf("### %s `%s`\n\n%s\n\n", t.category.c_str(), t.name.c_str(), t.doc.c_str());
  if (t.options.empty()) {
    std::printf("No options.\n\n");
    return;
  }
  std::printf("| option | type | default | description |\n|---|---|---|---|\n");
  for (const auto& o : t.options) {
    std::printf("| `%s` | %s | `%s` | %s |\n", o.name.c_str(), o.type.to_string().c_str(),
                default_text(o).c_str(), o.doc.c_str());
  }
  std::printf("\n");
}

}  // namespace

void add_registry_command(CLI::App* app) {
  struct Args {
    std::string category;
    std::string type;
    std::string format = "text";
  };
  auto args = std::make_shared<Args>();
  auto* cmd = app->add_subcommand(
      "registry",
      "List registry categories, the types registered in each, and every type's options\n"
      "(name, type, default, description). With CATEGORY, that category's types in full; with\n"
      "CATEGORY TYPE, one type. --format markdown generates the configuration reference.");
  cmd->add_option("category", args->category, "Category name, e.g. Transform");
  cmd->add_option("type", args->type, "Type name within the category");
  cmd->add_option("--format", args->format, "text | markdown | json")
      ->capture_default_str()
      ->check(CLI::IsMember({"text", "markdown", "json"}));
  cmd->callback([args] {
    Registry registry;
    register_all_modules(&registry);
    std::vector<TypeInfo> types;
    std::vector<CategoryInfo> categories;
    if (!args->type.empty()) {
      types.push_back(registry.type(args->category, args->type));
      categories.push_back(registry.category(args->category));
    } else if (!args->category.empty()) {
      categories.push_back(registry.category(args->category));
      for (const auto& name : categories.back().types) types.push_back(registry.type(args->category, name));
    } else {
      categories = registry.categories();
      for (const auto& c : categories) {
        for (const auto& name : c.types) types.push_back(registry.type(c.name, name));
      }
    }

    if (args->format == "json") {
      nlohmann::ordered_json out;
      out["categories"] = nlohmann::ordered_json::array();
      for (const auto& c : categories) {
        out["categories"].push_back(
            {{"name", c.name}, {"owner", c.owner}, {"doc", c.doc}, {"types", c.types}});
      }
      out["types"] = nlohmann::ordered_json::array();
      for (const auto& t : types) out["types"].push_back(type_json(t));
      std::printf("%s\n", out.dump(2).c_str());
      return;
    }
    const bool markdown = args->format == "markdown";
    if (args->type.empty()) {
      if (markdown) std::printf("| category | layer | types | description |\n|---|---|---|---|\n");
      for (const auto& c : categories) {
        const std::string count = c.types.empty() ? "none registered" : std::to_string(c.types.size());
        if (markdown) {
          std::printf("| %s | %s | %s | %s |\n", c.name.c_str(), c.owner.c_str(), count.c_str(),
                      c.doc.c_str());
        } else {
          std::printf("%-18s %-8s %-16s %s\n", c.name.c_str(), c.owner.c_str(), count.c_str(), c.doc.c_str());
        }
      }
      std::printf("\n");
    }
    for (const auto& t : types) markdown ? print_type_markdown(t) : print_type_text(t);
  });
}

}  // namespace fluxvla::app
