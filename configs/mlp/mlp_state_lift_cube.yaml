# State-based closed-loop baseline (docs/eval.md): MlpPolicy on the robot state joined with the
# cube's pose (a privileged observation of the simulator), trained on scripted-expert demos of
# lift_cube and evaluated closed loop in the simulator after training.
#   fluxvla datagen sim configs/sim/datagen/lift_cube_states.yaml
#   fluxvla train configs/mlp/mlp_state_lift_cube.yaml          # then SimEvaluator on the artifact
_base_:
  - ../_base_/default_runtime.yaml
experiment: mlp_state_lift_cube
dataset_root: runs/datasets/sim_lift_cube_states
action_horizon: 10

data:
  dataset:
    type: LeRobotDataset
    root: ${dataset_root}
    delta_timestamps:
      observation.state: [0.0]
      observation.privileged.object_poses: [0.0]
    action_horizon: ${action_horizon}
  stats_source: metadata
  transforms:
    - type: Normalize
      modes: {observation.state: mean_std, observation.privileged.object_poses: mean_std, action: mean_std}
    - type: ConcatKeys
      keys: [observation.state, observation.privileged.object_poses]
      out: observation.state
  collator:
    type: DictCollator
    stack: ['observation.*', 'action*', episode_index, frame_index, index, timestamp]
  loader:
    batch_size: 64
    num_workers: 1
    shuffle: true
    seed: ${seed}

model:
  type: MlpPolicy
  hidden: 256
  depth: 3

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
