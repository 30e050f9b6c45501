# Camera demonstrations of the easiest task (agent view + wrist, 96 x 96, H.264) for the
# camera-based closed-loop baseline (configs/mlp/mlp_camera_lift_cube.yaml, docs/eval.md):
#   build/apps/fluxvla/fluxvla datagen sim configs/sim/datagen/lift_cube_cameras.yaml
datagen:
  tasks: [../tasks/lift_cube.yaml]
  episodes: 100
  workers: 2
  out: runs/datasets/sim_lift_cube_cameras
  image_width: 96
  image_height: 96
  codec: h264
  seed: 0
  waypoint_noise: 0.005
  action_noise: 0.05
