# Scripted-expert demonstrations of the spatial suite (docs/sim.md):
#   build/apps/fluxvla/fluxvla datagen sim configs/sim/datagen/spatial_demos.yaml --workers 2
datagen:
  tasks: [../tasks/lift_cube.yaml, ../tasks/cube_on_plate.yaml, ../tasks/cube_in_bin.yaml]
  episodes: 20
  workers: 2
  out: runs/datasets/sim_spatial
  format: v3.0
  image_width: 224
  image_height: 224
  seed: 0
