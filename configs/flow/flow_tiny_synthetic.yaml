# The flow-matching family (FlowMatchingPolicy, pi0 convention, training-time RTC) on the same
# synthetic data and pipeline as the MlpPolicy reference:
#   fluxvla datagen synthetic data/synthetic_reach --episodes 12
#   fluxvla train configs/flow/flow_tiny_synthetic.yaml
_base_:
  - ../mlp/mlp_tiny_synthetic.yaml
experiment: flow_tiny_synthetic
model:
  _delete_: true
  type: FlowMatchingPolicy
  width: 64
  head: {type: CrossAttentionFlowHead, depth: 2, heads: 4, time_conditioning: add}
  vision: {type: ConvEncoder, channels: [8, 16, 32]}
  convention: pi0
  num_steps: 10
  rtc_max_delay: 3
train:
  max_steps: 600
