# Media formats of fluxvla::io (safetensors, npy, JPEG, video): sources and libraries, included by
# CMakeLists.txt next to this file. FFmpeg 5.1 through pkg-config, libturbojpeg through its CMake
# config (both Debian packages, see docs/io_media.md).
find_package(PkgConfig REQUIRED)
pkg_check_modules(FLUXVLA_FFMPEG REQUIRED IMPORTED_TARGET libavformat libavcodec libswscale libavutil)
find_package(libjpeg-turbo CONFIG REQUIRED)
set(FLUXVLA_IO_MEDIA_SOURCES
  ${CMAKE_CURRENT_LIST_DIR}/atomic_file_writer.cc
  ${CMAKE_CURRENT_LIST_DIR}/ffmpeg_support.cc
  ${CMAKE_CURRENT_LIST_DIR}/jpeg.cc
  ${CMAKE_CURRENT_LIST_DIR}/mapped_file.cc
  ${CMAKE_CURRENT_LIST_DIR}/npy.cc
  ${CMAKE_CURRENT_LIST_DIR}/safetensors.cc
  ${CMAKE_CURRENT_LIST_DIR}/safetensors_checkpoint.cc
  ${CMAKE_CURRENT_LIST_DIR}/video_concat.cc
  ${CMAKE_CURRENT_LIST_DIR}/video_decoder.cc
  ${CMAKE_CURRENT_LIST_DIR}/video_decoder_cache.cc
  ${CMAKE_CURRENT_LIST_DIR}/video_encoder.cc
  ${CMAKE_CURRENT_LIST_DIR}/video_probe.cc
)
set(FLUXVLA_IO_MEDIA_LIBS PkgConfig::FLUXVLA_FFMPEG libjpeg-turbo::turbojpeg)
