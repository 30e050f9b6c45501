# Camera-based closed-loop baseline (docs/eval.md): MlpPolicy on the agent-view and wrist
# cameras plus the robot state (no privileged object pose: the cube is found in the images),
# trained on scripted-expert demos of lift_cube and evaluated closed loop after training.
#   fluxvla datagen sim configs/sim/datagen/lift_cube_cameras.yaml
#   fluxvla train configs/mlp/mlp_camera_lift_cube.yaml
_base_:
  - ../_base_/default_runtime.yaml
experiment: mlp_camera_lift_cube
dataset_root: runs/datasets/sim_lift_cube_cameras
action_horizon: 10

data:
  dataset:
    type: LeRobotDataset
    root: ${dataset_root}
    delta_timestamps:
      observation.images.agentview: [0.0]
      observation.images.wrist: [0.0]
      observation.state: [0.0]
    action_horizon: ${action_horizon}
  stats_source: metadata
  transforms:
    - type: Normalize
      modes: {observation.state: mean_std, action: mean_std}
    - type: NormalizeImages
      mode: minus_one_to_one
  collator:
    type: DictCollator
    stack: ['observation.*', 'action*', episode_index, frame_index, index, timestamp]
  loader:
    batch_size: 32
    num_workers: 1
    shuffle: true
    seed: ${seed}

model:
  type: MlpPolicy
  hidden: 256
  depth: 2
  vision: {type: ConvEncoder, channels: [16, 32, 64]}

train:
  max_steps: 3000
  log_every_steps: 100
  grad_clip_norm: 1.0
  optimizer: {type: AdamW, lr: 1.0e-3, weight_decay: 1.0e-4}
  scheduler: {type: WarmupCosine, warmup_steps: 100, min_lr_ratio: 0.05}
  checkpoint: {every_steps: 1000, keep_last: 1}
  eval_after_train: true

eval:
  type: SimEvaluator
  tasks: [lift_cube]
  trials: 50
  execute_steps: 5
  workers: 2
  videos: 2
