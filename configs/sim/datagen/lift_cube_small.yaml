# A small camera dataset of the easiest task, for tests and the quickstart (128 x 128, AV1).
datagen:
  tasks: [../tasks/lift_cube.yaml]
  episodes: 4
  workers: 1
  out: runs/datasets/sim_lift_cube
  image_width: 128
  image_height: 128
