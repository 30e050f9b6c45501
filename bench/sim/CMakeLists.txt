# sim benchmarks (bench/sim/sim_bench.py): the datagen comparison's replay source, physics-only,
# render-only and encoder timings (sim_physics_bench), and control-step timing of a task's env
# (sim_step_bench, beside gym-aloha's env.step).
add_executable(sim_physics_bench sim_physics_bench.cc)
target_link_libraries(sim_physics_bench PRIVATE fluxvla::sim fluxvla::io)
fluxvla_project_target(sim_physics_bench)

add_executable(sim_step_bench sim_step_bench.cc)
target_link_libraries(sim_step_bench PRIVATE fluxvla::sim fluxvla::io)
fluxvla_project_target(sim_step_bench)
