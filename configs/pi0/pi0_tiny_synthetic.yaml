# The VLM + action-expert family (Pi0Policy, variant pi0) on the synthetic reach data and pipeline
# of the MlpPolicy reference: SigLIP 8x8 patches of the 64x64 camera and the prompt form a cached,
# bidirectional prefix; the state token and the noisy action chunk run through the action expert.
#   fluxvla datagen synthetic data/synthetic_reach --episodes 12
#   fluxvla train configs/pi0/pi0_tiny_synthetic.yaml
_base_:
  - ../mlp/mlp_tiny_synthetic.yaml
experiment: pi0_tiny_synthetic
model:
  _delete_: true
  type: Pi0Policy
  variant: pi0
  decoder_family: gemma
  width: 64
  depth: 2
  heads: 4
  kv_heads: 1
  head_dim: 16
  intermediate_size: 128
  expert_width: 32
  expert_intermediate_size: 64
  vision: {type: SiglipVision, patch_size: 8, width: 32, depth: 1, heads: 2}
  num_steps: 10
  rtc_max_delay: 3
train:
  max_steps: 600
