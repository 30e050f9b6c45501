# Quickstart experiment: train a tiny pi0-pattern policy on the simulated pick dataset, evaluate
# it in closed loop, and deploy it with RTC and joint-space post-processing.
_base_:
  - ../_base_/default_runtime.yaml
  - ../_base_/datasets/sim_pick_lerobot.yaml
  - ../_base_/models/pi0_tiny.yaml
  - ../_base_/schedules/adamw_cosine.yaml

experiment: pi0_tiny_sim_pick

train:
  max_steps: 1500
  optimizer:
    lr: 1.0e-4

eval:
  type: SimEvaluator
  task:
    type: PickCube
  episodes: 20
  max_steps_per_episode: 300

inference:
  runner:
    type: ChunkedInferenceRunner
    publish_rate_hz: ${fps}
    rtc:
      mode: guidance_direct
      schedule: exp
      max_guidance_weight: 5.0
  postprocess:
    type: JointMpc
    mode: tracking
    joint_indices: [0, 1, 2, 3, 4, 5, 7, 8, 9, 10, 11, 12]   # grippers 6 and 13 pass through
    stitch_steps: 5
    max_velocity: [3.0]
    max_acceleration: [15.0]
    max_jerk: [60.0]
