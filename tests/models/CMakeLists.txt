# fluxvla::models tests: one executable (each source includes libtorch, ~12-18 s per unit; one link).
fluxvla_add_test(models_test
  SOURCES autoregressive_policy_test.cc blocks_transformer_test.cc blocks_vision_test.cc encoders_test.cc linear_test.cc pi0_policy_test.cc policies_test.cc
          weights_test.cc
  LIBS fluxvla::models
  LABELS models)
fluxvla_use_torch(models_test)

# Driven by tests/interop/test_models_parity.py (HF transformers reference).
add_executable(model_parity_tool tools/model_parity_tool.cc)
target_link_libraries(model_parity_tool PRIVATE fluxvla::models nlohmann_json::nlohmann_json)
fluxvla_project_target(model_parity_tool)
fluxvla_use_torch(model_parity_tool)
