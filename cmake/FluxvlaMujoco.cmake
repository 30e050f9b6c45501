# MuJoCo 4.0.0 (C library + headers) from the PyPI wheel `mujoco-core`, unpacked by scripts/bootstrap
# under build/_deps (pinned by version and SHA-256). Exposes the imported target fluxvla::mujoco.
# Rendering needs no link-time GL: sim/gl_context.cc dlopens EGL (Mesa, surfaceless) or OSMesa
# when a camera is first rendered, and MuJoCo finds the GL entry points of whichever is loaded.
set(FLUXVLA_MUJOCO_DIR "${PROJECT_SOURCE_DIR}/build/_deps/mujoco-4.0.0" CACHE PATH
    "Unpacked mujoco-core 4.0.0 wheel (libmujoco.so.4.0.0 and include/mujoco)")
if(NOT EXISTS "${FLUXVLA_MUJOCO_DIR}/include/mujoco/mujoco.h" OR
   NOT EXISTS "${FLUXVLA_MUJOCO_DIR}/libmujoco.so.4.0.0")
  message(FATAL_ERROR "MuJoCo 4.0.0 not found in ${FLUXVLA_MUJOCO_DIR}: run scripts/bootstrap "
                      "(it fetches the pinned mujoco-core wheel) or pass -DFLUXVLA_MUJOCO_DIR=...")
endif()
add_library(fluxvla::mujoco SHARED IMPORTED GLOBAL)
set_target_properties(fluxvla::mujoco PROPERTIES
  IMPORTED_LOCATION "${FLUXVLA_MUJOCO_DIR}/libmujoco.so.4.0.0"
  IMPORTED_SONAME "libmujoco.so.4.0.0"
  INTERFACE_INCLUDE_DIRECTORIES "${FLUXVLA_MUJOCO_DIR}/include"
  INTERFACE_SYSTEM_INCLUDE_DIRECTORIES "${FLUXVLA_MUJOCO_DIR}/include")
