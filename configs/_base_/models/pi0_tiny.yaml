# A pi0-pattern policy (Pi0Policy, docs/models.md) small enough to train on a 2-core CPU in
# minutes: SigLIP patches of the cameras + the prompt as a bidirectional prefix computed once into
# a KV cache, an action expert suffix (state token + noisy chunk) attending to it, flow matching
# with x_t = (1-t) a + t eps, integrated from t=1 to t=0. Action / state sizes, cameras and the
# vocabulary come from the data (ModelEnv); the tokenizer is the data pipeline's.
model:
  type: Pi0Policy
  variant: pi0
  decoder_family: gemma
  width: 128
  depth: 2
  heads: 4
  kv_heads: 1
  head_dim: 32
  intermediate_size: 256
  expert_width: 64
  expert_intermediate_size: 128
  vision: {type: SiglipVision, patch_size: 16, width: 64, depth: 2, heads: 4}
  num_steps: 10
