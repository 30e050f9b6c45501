# CLI behaviour tests run the real `fluxvla` binary.
add_test(NAME apps_cli_test
  COMMAND ${CMAKE_COMMAND} -E env FLUXVLA_BIN=$<TARGET_FILE:fluxvla> FLUXVLA_SOURCE_DIR=${PROJECT_SOURCE_DIR}
          bash ${CMAKE_CURRENT_SOURCE_DIR}/cli_test.sh)
set_tests_properties(apps_cli_test PROPERTIES LABELS apps TIMEOUT 120)
