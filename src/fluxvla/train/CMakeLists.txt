# fluxvla::train — run directory, checkpoints, metrics, artifact manifest (and, as they land,
# the runner, optimizers, schedules and distributed training on libtorch).
find_package(PkgConfig REQUIRED)
pkg_check_modules(SODIUM REQUIRED IMPORTED_TARGET libsodium)  # SHA-256 of artifact files
fluxvla_add_library(train
  SOURCES
    artifact_manifest.cc
    checkpoint_store.cc
    metrics_log.cc
  PUBLIC_LIBS fluxvla::data fluxvla::io
  PRIVATE_LIBS PkgConfig::SODIUM)
