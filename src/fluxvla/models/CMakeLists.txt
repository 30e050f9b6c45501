# fluxvla::models — building blocks (norms, attention, rotary, KV cache, transformer blocks,
# vision encoders), weight import/export. The only layer below train that includes libtorch.
# Each source here includes <torch/torch.h> (~12-18 s per unit on 2 cores, stack_notes.md), so the
# blocks are grouped into few units; headers stay one concept each.
fluxvla_add_library(models
  SOURCES
    action_expert.cc
    blocks_transformer.cc
    blocks_vision.cc
    encoders.cc
    flow_matching.cc
    linear.cc
    torch_pickle.cc
    weights.cc
  PUBLIC_LIBS fluxvla::io fluxvla::data)
# fluxvla::data for the action-bin tokenizer (AutoregressivePolicy). Safe next to libtorch: data
# dlopens libsentencepiece through a shim (data/tokenizers/sentencepiece_shim.cc), so its bundled
# protobuf-lite never meets libtorch's libprotobuf in one process.
fluxvla_use_torch(fluxvla_models)

# The VLA contract and the policy families (each family one unit).
target_sources(fluxvla_models PRIVATE vla.cc policies/autoregressive_policy.cc policies/flow_matching_policy.cc
                                      policies/mlp_policy.cc policies/pi0_policy.cc)
