add_executable(fluxvla
  main.cc
  commands_config.cc
  commands_data.cc
  commands_datagen.cc
  commands_dataset.cc
  commands_io.cc
  commands_infer.cc
  commands_io_parquet.cc
  commands_postprocess.cc
  commands_registry.cc
  commands_serve.cc
  commands_sim.cc
  modules.cc
  svg_plot.cc)
target_link_libraries(fluxvla PRIVATE fluxvla::core fluxvla::io fluxvla::data fluxvla::runtime fluxvla::sim fluxvla::serve CLI11::CLI11)
target_include_directories(fluxvla PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
fluxvla_project_target(fluxvla)

if(FLUXVLA_WITH_TORCH)
  # train / eval / artifact commands; modules.cc registers the libtorch layers.
  target_sources(fluxvla PRIVATE commands_train.cc)
  target_link_libraries(fluxvla PRIVATE fluxvla::eval fluxvla::train fluxvla::models)
  target_compile_definitions(fluxvla PRIVATE FLUXVLA_WITH_TORCH=1)
endif()
