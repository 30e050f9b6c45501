# State-only demonstrations of the easiest task (no cameras: nothing is rendered or encoded), for
# the state-based closed-loop baseline (configs/mlp/mlp_state_lift_cube.yaml, docs/eval.md):
#   build/apps/fluxvla/fluxvla datagen sim configs/sim/datagen/lift_cube_states.yaml
datagen:
  tasks: [../tasks/lift_cube.yaml]
  episodes: 100
  workers: 2
  out: runs/datasets/sim_lift_cube_states
  cameras: []
  seed: 0
  waypoint_noise: 0.005
  action_noise: 0.05
