# State-only demonstrations of gym-aloha's transfer-cube scene (our bimanual expert in our sim),
# for the sim-to-sim baseline (configs/mlp/mlp_state_aloha_transfer_cube.yaml, docs/eval.md):
#   build/apps/fluxvla/fluxvla datagen sim configs/sim/datagen/aloha_transfer_cube_states.yaml
datagen:
  tasks: [../tasks/aloha_transfer_cube.yaml]
  episodes: 100
  workers: 2
  out: runs/datasets/sim_aloha_transfer_cube_states
  cameras: []
  seed: 0
  action_noise: 0.02
