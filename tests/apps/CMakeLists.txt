# CLI behaviour tests run the real `fluxvla` binary.
add_test(NAME apps_cli_test
  COMMAND ${CMAKE_COMMAND} -E env FLUXVLA_BIN=$<TARGET_FILE:fluxvla> FLUXVLA_SOURCE_DIR=${PROJECT_SOURCE_DIR}
          bash ${CMAKE_CURRENT_SOURCE_DIR}/cli_test.sh)
set_tests_properties(apps_cli_test PROPERTIES LABELS apps TIMEOUT 120)

# Every registered type builds from its defaults (STYLE.md 9), through the CLI's own
# register_all_modules (compiled in from apps/fluxvla/modules.cc). Links libtorch.
if(FLUXVLA_WITH_TORCH)
  fluxvla_add_test(apps_registry_defaults_test
    SOURCES registry_defaults_test.cc ${PROJECT_SOURCE_DIR}/apps/fluxvla/modules.cc
    LIBS fluxvla::eval fluxvla::train fluxvla::models fluxvla::runtime fluxvla::sim fluxvla::data LABELS apps)
  target_include_directories(apps_registry_defaults_test PRIVATE ${PROJECT_SOURCE_DIR}/apps/fluxvla
                                                                 ${PROJECT_SOURCE_DIR}/tests/models)
  # No shared PCH: this define differs from the PCH build (GCC would refuse it).
  target_compile_definitions(apps_registry_defaults_test PRIVATE FLUXVLA_WITH_TORCH=1)
endif()
