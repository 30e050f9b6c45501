# fluxvla::data — LeRobot datasets (and, as they land, windows, transforms, tokenizers, loader).
# Depends on io and core; never on libtorch.
fluxvla_add_library(data
  SOURCES
    lerobot/aloha_hdf5.cc
    lerobot/convert.cc
    lerobot/dataset.cc
    lerobot/episode_index.cc
    lerobot/info.cc
    lerobot/stats.cc
    lerobot/validate.cc
    lerobot/writer.cc
  PUBLIC_LIBS fluxvla::io)
