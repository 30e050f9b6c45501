// fluxvla: the engine's command-line entry point. Catches errors at this boundary and prints
// them with their context chain; exit codes: 0 ok, 1 error, 2 usage.
#include <malloc.h>

#include <cstdio>

#include <CLI/CLI.hpp>

#include "commands.h"
#include "fluxvla/core/error.h"
#include "fluxvla/core/logging.h"
#include "fluxvla/core/version.h"

int main(int argc, char** argv) {
  // Sample buffers (decoded frames, float images, batches) of ~0.1-1 MB are allocated and freed
  // for every sample. glibc serves them with fresh mmaps and trims freed heap back to the kernel,
  // so each sample paid its page faults again (~30% of the pipeline benchmark's time,
  // docs/data_pipeline.md). Keep them on the heap and keep freed memory in the process.
  mallopt(M_MMAP_THRESHOLD, 64 << 20);
  mallopt(M_TRIM_THRESHOLD, 512 << 20);
  CLI::App app{
      "FluxVLA Engine: configuration-driven vision-language-action policies, from LeRobot datasets\n"
      "to training, evaluation and real-time deployment.\n"
      "Run `fluxvla <command> --help` for a command's options.",
      "fluxvla"};
  app.require_subcommand(1);
  std::string log_level = "info";
  app.add_option("--log-level", log_level, "Log verbosity: debug | info | warn | error | off")
      ->capture_default_str()
      ->check(CLI::IsMember({"debug", "info", "warn", "error", "off"}))
      ->each([](const std::string& level) { fluxvla::set_log_level(fluxvla::parse_log_level(level)); });

  auto* version = app.add_subcommand("version", "Print the engine version and build.");
  version->callback([] { std::printf("%s\n", fluxvla::engine_version_long().c_str()); });
  fluxvla::app::add_config_command(&app);
  fluxvla::app::add_data_command(&app);
  fluxvla::app::add_datagen_command(&app);
  fluxvla::app::add_dataset_command(&app);
  fluxvla::app::add_registry_command(&app);
  fluxvla::app::add_io_command(&app);
  fluxvla::app::add_postprocess_command(&app);
  fluxvla::app::add_sim_command(&app);
  fluxvla::app::add_serve_command(&app);
#ifdef FLUXVLA_WITH_TORCH
  fluxvla::app::add_train_command(&app);
  fluxvla::app::add_eval_command(&app);
  fluxvla::app::add_artifact_command(&app);
#endif
  fluxvla::app::add_infer_command(&app);

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    app.exit(e);  // prints the usage message
    return 2;
  } catch (const fluxvla::Error& e) {
    std::fprintf(stderr, "fluxvla: error: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fluxvla: internal error: %s\n", e.what());
    return 1;
  }
  return 0;
}
