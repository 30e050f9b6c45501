# The demo's sample pipeline (scripts/demo step 3): the quickstart's data section on the demo's
# recorded dataset (set data.dataset.root), with pi0.5-style prompts, delta actions, padding to
# a 32-dim layout and training-time augmentation. Try:
#   fluxvla data preview configs/demo/sample_pipeline.yaml --set data.dataset.root=DIR --index 0
_base_:
  - ../_base_/datasets/sim_pick_lerobot.yaml
  - ../_base_/models/pi0_tiny.yaml
action_horizon: 10
data:
  dataset:
    delta_timestamps:
      observation.images.top: [0.0]
      observation.state: [-0.0333333333, 0.0]   # one step of history
  stats_source: compute_transformed              # exact, of the delta actions Normalize sees
  transforms:
    - {type: DeltaActions, mask: [true, true, true, true, true, false]}   # joint 5 (gripper) stays absolute
    - {type: Normalize, modes: {observation.state: mean_std, action: quantile}}
    - {type: PromptTemplate, template: task_state}
    - {type: PadDim, dims: {observation.state: 32, action: 32}}
    - {type: RandomCrop, size: [56, 84]}
    - {type: ColorJitter, brightness: 0.2, contrast: 0.2, saturation: 0.2, hue: 0.02}
    - {type: ResizeImages, size: [96, 96], interpolation: area}
    - {type: NormalizeImages, mode: minus_one_to_one}
    - type: Tokenize
      tokenizer: {type: ByteLevelBPE, tokenizer_path: assets/tokenizers/tiny_bpe}
      max_length: 48
  loader:
    batch_size: 4
    num_workers: 2
