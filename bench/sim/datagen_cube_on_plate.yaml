# bench/sim/sim_datagen_bench.py's dataset: scripted-expert demonstrations of cube_on_plate with
# two 224x224 cameras (agentview, wrist), AV1 (SVT-AV1, crf 30, g 2, one encoder thread per worker).
# `out` is overridden by the benchmark (a temporary folder per run).
datagen:
  tasks: [../../configs/sim/tasks/cube_on_plate.yaml]
  episodes: 10
  workers: 1
  out: runs/datasets/bench_sim_cube_on_plate
  format: v3.0
  image_width: 224
  image_height: 224
  cameras: [agentview, robot/wrist]
  codec: av1
  crf: 30
  seed: 0
  progress: false
