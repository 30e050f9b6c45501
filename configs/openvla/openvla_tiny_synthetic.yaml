# The autoregressive action-token family (AutoregressivePolicy, the OpenVLA pattern) on the same
# synthetic data as the MlpPolicy reference: a tiny SigLIP-layout ViT (16x16 patches of the 64x64
# camera) + the state token + the prompt in front of the 8 x 6 binned action tokens, a 2-layer
# Llama-style decoder, greedy decoding. Actions are normalized min_max to [-1, 1] (OpenVLA
# normalizes to [-1, 1] by q01 / q99 bounds), the range the 64 bins cover.
#   fluxvla datagen synthetic data/synthetic_reach --episodes 12
#   fluxvla train configs/openvla/openvla_tiny_synthetic.yaml
_base_:
  - ../mlp/mlp_tiny_synthetic.yaml
experiment: openvla_tiny_synthetic
data:
  transforms:
    - type: Normalize
      modes: {observation.state: mean_std, action: min_max}
    - type: NormalizeImages
      mode: minus_one_to_one
    - type: PromptTemplate
      template: raw_task
    - type: Tokenize
      tokenizer: {type: ByteLevelBPE, tokenizer_path: assets/tokenizers/tiny_bpe}
      max_length: 16
model:
  _delete_: true
  type: AutoregressivePolicy
  width: 64
  depth: 2
  heads: 4
  intermediate_size: 128
  decoder_family: llama
  vision: {type: SiglipVision, patch_size: 16, width: 64, depth: 1, heads: 4, intermediate_size: 128}
  use_state: true
  action_tokens: append
  bins: {num_bins: 64, min_action: -1.0, max_action: 1.0}
train:
  max_steps: 1200
