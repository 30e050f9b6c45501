# The simulation layer (src/fluxvla/sim): scenes, rendering, predicates, physics sanity, envs,
# experts on every shipped task, data generation. No libtorch.
foreach(name scene render predicates physics env datagen sim_operator)
  fluxvla_add_test(sim_${name}_test SOURCES ${name}_test.cc sim_test_util.h LIBS fluxvla::sim LABELS sim)
endforeach()
# Every shipped task's expert over its 50 evaluation seeds (~1 min state-only).
fluxvla_add_test(sim_expert_test SOURCES expert_test.cc sim_test_util.h LIBS fluxvla::sim LABELS sim TIMEOUT 900)
# The backend comparison forks renderers, so it runs in a process that has not rendered yet.
add_test(NAME sim_render_backends_test COMMAND sim_render_test --gtest_filter=RenderTest.EglAndOsMesaAgree)
set_tests_properties(sim_render_backends_test PROPERTIES LABELS sim TIMEOUT 120
  ENVIRONMENT "FLUXVLA_SOURCE_DIR=${PROJECT_SOURCE_DIR};FLUXVLA_BINARY_DIR=${PROJECT_BINARY_DIR}")
set_property(GLOBAL APPEND PROPERTY FLUXVLA_ROBOT_SIDE_TESTS sim_sim_operator_test)
