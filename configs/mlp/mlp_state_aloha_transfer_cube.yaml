# Sim-to-sim baseline (docs/eval.md): MlpPolicy on the 14 joint positions of the two arms joined
# with the cube's pose, trained on our bimanual expert's demos of gym-aloha's transfer-cube scene
# in our simulator, then evaluated in our simulator (this eval section) and in gym-aloha's own env
# through the environment bridge (configs/eval/gym_aloha_transfer_cube.yaml).
#   fluxvla datagen sim configs/sim/datagen/aloha_transfer_cube_states.yaml
#   fluxvla train configs/mlp/mlp_state_aloha_transfer_cube.yaml
_base_:
  - ../_base_/default_runtime.yaml
experiment: mlp_state_aloha_transfer_cube
dataset_root: runs/datasets/sim_aloha_transfer_cube_states
action_horizon: 20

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
  tasks: [aloha_transfer_cube]
  trials: 50
  execute_steps: 10
  workers: 2
  videos: 2
