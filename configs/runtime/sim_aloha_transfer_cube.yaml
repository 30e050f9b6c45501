# Deployment of a bimanual ALOHA policy (14 joint positions at 50 Hz) on the real-time simulated
# robot, with joint MPC post-processing (grippers 6 and 13 pass through) stitched across chunks:
#   fluxvla infer configs/runtime/sim_aloha_transfer_cube.yaml \
#     --artifact runs/mlp_state_aloha_transfer_cube/artifact
runtime:
  asynchronous: true
  execute_steps: 10
  duration_s: 20
  on_sensor_loss: hold
  rtc: {route: none}
operator:
  type: SimOperator
  task: aloha_transfer_cube
  sim:
    state_latency_s: 0.002
    camera_latency_s: 0.02
    jitter_s: 0.002
inference:
  postprocess:
    type: JointMpc
    joint_indices: [0, 1, 2, 3, 4, 5, 7, 8, 9, 10, 11, 12]
    stitch_steps: 2
    max_velocity: [3.0]
    max_acceleration: [30.0]
    max_jerk: [600.0]
    period_s: 0.02
