// `fluxvla config resolve CONFIG [--set path=value]... [--format yaml|json] [--raw]`
#include <cstdio>
#include <nlohmann/json.hpp>

#include "commands.h"
#include "fluxvla/core/config_io.h"
#include "fluxvla/core/config_loader.h"

namespace fluxvla::app {

void add_config_command(CLI::App* app) {
  auto* config = app->add_subcommand("config", "Work with experiment configuration files.");
  config->require_subcommand(1);

  struct ResolveArgs {
    std::string path;
    std::vector<std::string> overrides;
    std::string format = "yaml";
    bool raw = false;
  };
  auto args = std::make_shared<ResolveArgs>();
  auto* resolve = config->add_subcommand(
      "resolve",
      "Load CONFIG with its _base_ files, apply --set overrides and ${...} interpolation, and print\n"
      "the merged configuration. See docs/configuration.md for the language.");
  resolve->add_option("config", args->path, "Experiment config file (YAML)")
      ->required()
      ->check(CLI::ExistingFile);
  resolve
      ->add_option("--set", args->overrides,
                   "Override a value: path=value, typed by YAML (e.g. train.max_steps=100,\n"
                   "data.transforms[2].size=[96,96], model.new_key=\"text\"). Repeatable.")
      ->take_all();
  resolve->add_option("--format", args->format, "Output format: yaml | json")
      ->capture_default_str()
      ->check(CLI::IsMember({"yaml", "json"}));
  resolve->add_flag("--raw", args->raw, "Merge and override only; leave ${...} references unresolved.");
  resolve->callback([args] {
    ConfigLoadOptions options;
    options.overrides = args->overrides;
    options.interpolate = !args->raw;
    const ConfigValue merged = load_config(args->path, options);
    if (args->format == "json") {
      std::printf("%s\n", to_json(merged).dump(2).c_str());
    } else {
      std::fputs(to_yaml(merged).c_str(), stdout);
    }
  });
}

}  // namespace fluxvla::app
