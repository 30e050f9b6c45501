# fluxvla::eval — evaluators on exported artifacts (offline action error; closed-loop simulation
# evaluators as they land). libtorch through the models it runs.
fluxvla_add_library(eval
  SOURCES
    offline_action_error.cc
  PUBLIC_LIBS fluxvla::train)
fluxvla_use_torch(fluxvla_eval)
