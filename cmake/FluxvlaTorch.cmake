# libtorch (Debian libtorch-dev 1.13, CPU) and the shared precompiled header.
#
# Every translation unit that includes <torch/torch.h> costs ~18 s and ~1.1 GB of RAM on the
# CI machine; with the precompiled header ~12 s. Keep such units few, and give each of their
# targets the PCH through fluxvla_use_torch(<target>), which reuses one PCH build for all of them.

find_package(Torch REQUIRED)

# libtorch 1.13's TorchConfig exports flags (e.g. -D_GLIBCXX_USE_CXX11_ABI) through
# TORCH_CXX_FLAGS; it also defines USE_C10D_GLOO when gloo headers are found (libgloo-dev).
add_library(fluxvla_torch_pch OBJECT ${PROJECT_SOURCE_DIR}/cmake/torch_pch.cc)
target_link_libraries(fluxvla_torch_pch PUBLIC ${TORCH_LIBRARIES})
target_include_directories(fluxvla_torch_pch SYSTEM PUBLIC ${TORCH_INCLUDE_DIRS})
target_precompile_headers(fluxvla_torch_pch PRIVATE <torch/torch.h>)
# Same warning flags as the consumers: -Wpedantic changes predefined macros, which GCC checks.
fluxvla_project_target(fluxvla_torch_pch)

# fluxvla_use_torch(<target>): link libtorch and reuse the shared precompiled header.
# GCC refuses a PCH built with other code-generation flags (-fPIC vs -fPIE), which is why the
# project leaves CMAKE_POSITION_INDEPENDENT_CODE off; -Winvalid-pch + -Werror make a mismatch
# a build error instead of a silent slow path.
# The target must not add compile definitions or options that change the PCH's meaning.
function(fluxvla_use_torch target)
  target_link_libraries(${target} PUBLIC ${TORCH_LIBRARIES})
  target_include_directories(${target} SYSTEM PUBLIC ${TORCH_INCLUDE_DIRS})
  target_precompile_headers(${target} REUSE_FROM fluxvla_torch_pch)
endfunction()
