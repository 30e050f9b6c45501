# The quickstart experiment that scripts/demo runs end to end (README "What the demo does"):
# scripted-expert demonstrations of lift_cube with two cameras -> this camera MlpPolicy (agent view
# + wrist 96 x 96 + robot state) -> closed-loop evaluation in the simulator -> a policy server ->
# the deployment runner against the real-time simulated robot.
#   fluxvla datagen sim configs/sim/datagen/lift_cube_cameras.yaml --out build/demo/demos --episodes 100
#   fluxvla train configs/quickstart/lift_cube_cameras.yaml --run-dir build/demo/run
_base_:
  - ../mlp/mlp_camera_lift_cube.yaml
experiment: quickstart_lift_cube_cameras
dataset_root: build/demo/demos

train:
  max_steps: 3000
  log_every_steps: 50
  checkpoint: {every_steps: 3000, keep_last: 1}
  eval_after_train: false   # scripts/demo runs the evaluation as its own step

eval:
  trials: 50
  workers: 2
  videos: 2
