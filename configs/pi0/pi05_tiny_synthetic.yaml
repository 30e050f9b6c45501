# Pi0Policy, variant pi05: no state token in the suffix; the normalized state is discretized into
# the prompt ("Task: ..., State: <bins>;\nAction: ", PromptTemplate task_state) and the flow time
# drives adaptive RMSNorm (adaRMS) in every action-expert layer.
#   fluxvla datagen synthetic data/synthetic_reach --episodes 12
#   fluxvla train configs/pi0/pi05_tiny_synthetic.yaml
_base_:
  - ./pi0_tiny_synthetic.yaml
experiment: pi05_tiny_synthetic
data:
  dataset:
    delta_timestamps:
      observation.images.top: [0.0]
      observation.state: [0.0]
  transforms:
    - type: Normalize
      modes: {observation.state: mean_std, action: mean_std}
    - type: NormalizeImages
      mode: minus_one_to_one
    - type: PromptTemplate
      template: task_state
      state_bins: 32
    - type: Tokenize
      tokenizer: {type: ByteLevelBPE, tokenizer_path: assets/tokenizers/tiny_bpe}
      max_length: 64
model:
  variant: pi05
