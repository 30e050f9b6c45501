# fluxvla::io — every byte of datasets and weights: Parquet, safetensors, npy, JPEG, video.
# Depends on core only; never on libtorch.
set(FLUXVLA_IO_SOURCES
  hdf5_file.cc
  png.cc
  parquet/compression.cc
  parquet/encoding.cc
  parquet/metadata.cc
  parquet/reader.cc
  parquet/schema.cc
  parquet/thrift_compact.cc
  parquet/writer.cc
)
# Media formats (safetensors, npy, JPEG, video) list their sources and libraries in media.cmake.
include(${CMAKE_CURRENT_SOURCE_DIR}/media.cmake)
find_package(Snappy REQUIRED)
find_package(zstd REQUIRED)
find_package(ZLIB REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(FLUXVLA_HDF5 REQUIRED IMPORTED_TARGET hdf5-serial)  # FindHDF5 needs the C language
pkg_check_modules(FLUXVLA_PNG REQUIRED IMPORTED_TARGET libpng)
fluxvla_add_library(io
  SOURCES ${FLUXVLA_IO_SOURCES} ${FLUXVLA_IO_MEDIA_SOURCES}
  PUBLIC_LIBS fluxvla::core
  PRIVATE_LIBS Snappy::snappy zstd::libzstd_shared ZLIB::ZLIB PkgConfig::FLUXVLA_HDF5 PkgConfig::FLUXVLA_PNG ${FLUXVLA_IO_MEDIA_LIBS})
