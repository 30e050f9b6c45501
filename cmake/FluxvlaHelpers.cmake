# Helpers shared by every layer: one warning policy, one way to add a library or a test.

set(FLUXVLA_WARNINGS -Wall -Wextra -Wpedantic -Wshadow=local -Wnon-virtual-dtor -Wno-missing-field-initializers)
if(FLUXVLA_WERROR)
  list(APPEND FLUXVLA_WARNINGS -Werror)
endif()

if(FLUXVLA_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
  # GCC's flow analysis under ASan instrumentation reports -Wmaybe-uninitialized inside libtorch's
  # inlined headers (c10::intrusive_ptr copies in optional<Generator>); the normal build has none.
  list(APPEND FLUXVLA_WARNINGS -Wno-maybe-uninitialized)
endif()

# fluxvla_project_target(target): warning flags and include root for project code only
# (third-party headers come in as SYSTEM includes, so their warnings never fail our build).
function(fluxvla_project_target target)
  target_compile_options(${target} PRIVATE ${FLUXVLA_WARNINGS})
endfunction()

# fluxvla_add_library(<name> SOURCES ... [PUBLIC_LIBS ...] [PRIVATE_LIBS ...])
# One static library per layer, target name fluxvla_<name>, alias fluxvla::<name>.
function(fluxvla_add_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_LIBS;PRIVATE_LIBS" ${ARGN})
  add_library(fluxvla_${name} STATIC ${ARG_SOURCES})
  add_library(fluxvla::${name} ALIAS fluxvla_${name})
  target_include_directories(fluxvla_${name} PUBLIC ${PROJECT_SOURCE_DIR}/src)
  target_link_libraries(fluxvla_${name} PUBLIC ${ARG_PUBLIC_LIBS} PRIVATE ${ARG_PRIVATE_LIBS})
  fluxvla_project_target(fluxvla_${name})
endfunction()

# fluxvla_add_test(<name> SOURCES ... LIBS ... [LABELS ...])
# One gtest executable registered with CTest; runs from the build tree with FLUXVLA_SOURCE_DIR
# set so tests can find configs/ and test data without hard-coded paths.
function(fluxvla_add_test name)
  cmake_parse_arguments(ARG "" "TIMEOUT" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} fluxvla_test_main GTest::gtest)
  fluxvla_project_target(${name})
  add_test(NAME ${name} COMMAND ${name})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 300)
  endif()
  set_tests_properties(${name} PROPERTIES
    ENVIRONMENT "FLUXVLA_SOURCE_DIR=${PROJECT_SOURCE_DIR};FLUXVLA_BINARY_DIR=${PROJECT_BINARY_DIR}"
    TIMEOUT ${ARG_TIMEOUT}
    LABELS "${ARG_LABELS}")
endfunction()
