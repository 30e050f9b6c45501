// Subcommands of the `fluxvla` CLI. Each add_* function attaches one subcommand to the app;
// the callback runs when it is selected. Errors propagate as fluxvla::Error to main().
#pragma once

#include <cstdint>
#include <string>

#include <CLI/CLI.hpp>

namespace fluxvla::app {

void add_config_command(CLI::App* app);
void add_data_command(CLI::App* app);
void add_datagen_command(CLI::App* app);
void add_dataset_command(CLI::App* app);
void add_registry_command(CLI::App* app);
void add_io_command(CLI::App* app);
void add_postprocess_command(CLI::App* app);
void add_sim_command(CLI::App* app);
// commands_serve.cc: `serve` (keygen / status everywhere; ARTIFACT with libtorch).
void add_serve_command(CLI::App* app);
// `artifact predict --observation` (commands_serve.cc, libtorch): one local prediction of a
// wire-format observation, written as .npy.
struct WireObservationPrediction {
  std::string artifact, observation, out = "actions.npy", model_out;
  uint64_t seed = 0;
  double fps = 0;
  int64_t denoising_steps = 0;
};
void predict_wire_observation(const WireObservationPrediction& p);
// `datagen sim`, attached by add_datagen_command (commands_sim.cc).
void add_datagen_sim_command(CLI::App* datagen);
// libtorch layers (FLUXVLA_WITH_TORCH): commands_train.cc
void add_train_command(CLI::App* app);
void add_eval_command(CLI::App* app);
void add_artifact_command(CLI::App* app);
// commands_infer.cc (everywhere: --remote; --artifact needs libtorch)
void add_infer_command(CLI::App* app);

}  // namespace fluxvla::app
