# Reference small experiment (trains on this 2-core CPU in about a minute): the direct-regression
# MlpPolicy on a synthetic LeRobot dataset (`fluxvla datagen synthetic`), episodes 0-9 for
# training and 10-11 held out for the offline evaluator that runs after training.
#   fluxvla datagen synthetic data/synthetic_reach --episodes 12
#   fluxvla train configs/mlp/mlp_tiny_synthetic.yaml
_base_:
  - ../_base_/default_runtime.yaml
experiment: mlp_tiny_synthetic
dataset_root: data/synthetic_reach
fps: 10
action_horizon: 8

data:
  dataset:
    type: LeRobotDataset
    root: ${dataset_root}
    delta_timestamps:
      observation.images.top: [0.0]
      observation.state: [-0.1, 0.0]
    action_horizon: ${action_horizon}
    episodes: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
  stats_source: compute
  transforms:
    - type: Normalize
      modes: {observation.state: mean_std, action: mean_std}
    - type: NormalizeImages
      mode: minus_one_to_one
    - type: PromptTemplate
      template: raw_task
    - type: Tokenize
      tokenizer: {type: ByteLevelBPE, tokenizer_path: assets/tokenizers/tiny_bpe}
      max_length: 16
  collator:
    type: DictCollator
    stack: ['observation.*', 'action*', 'lang.*', episode_index, frame_index, index, timestamp]
  loader:
    batch_size: 16
    num_workers: 1
    seed: ${seed}

model:
  type: MlpPolicy
  hidden: 128
  depth: 2
  vision: {type: ConvEncoder, channels: [8, 16, 32]}
  token_embedding_dim: 16

train:
  max_steps: 300
  log_every_steps: 25
  grad_clip_norm: 1.0
  optimizer: {type: AdamW, lr: 2.0e-3, weight_decay: 1.0e-4}
  scheduler: {type: WarmupCosine, warmup_steps: 20, min_lr_ratio: 0.05}
  checkpoint: {every_steps: 100, keep_last: 2}
  eval_after_train: true

eval:
  type: OfflineActionError
  episodes: [10, 11]
