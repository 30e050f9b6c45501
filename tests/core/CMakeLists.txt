foreach(name array config_io config_loader config_path config_value dtype logging options registry rng sample text thread_pool timing)
  fluxvla_add_test(core_${name}_test SOURCES ${name}_test.cc LIBS fluxvla::core LABELS core)
endforeach()
