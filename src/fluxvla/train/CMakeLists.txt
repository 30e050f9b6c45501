# fluxvla::train — the training runner, optimizers and schedules, distributed data parallel
# (c10d Gloo), checkpoints, metrics, the policy artifact. libtorch.
find_package(PkgConfig REQUIRED)
pkg_check_modules(SODIUM REQUIRED IMPORTED_TARGET libsodium)  # SHA-256 of artifact files
fluxvla_add_library(train
  SOURCES
    artifact.cc
    artifact_manifest.cc
    checkpoint_store.cc
    distributed.cc
    metrics_log.cc
    optimization.cc
    trainer.cc
  PUBLIC_LIBS fluxvla::models fluxvla::data fluxvla::io
  PRIVATE_LIBS PkgConfig::SODIUM)
fluxvla_use_torch(fluxvla_train)
