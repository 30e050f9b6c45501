# Deployment of a lift_cube policy on the real-time simulated robot (docs/runtime.md):
#   fluxvla infer configs/runtime/sim_lift_cube.yaml --artifact runs/mlp_state_lift_cube/artifact
runtime:
  asynchronous: true
  execute_steps: 4        # a new request every 4 ticks; the chunk in flight keeps executing
  duration_s: 0
  episodes: 5
  on_sensor_loss: hold
  rtc: {route: none}      # MlpPolicy has no RTC; flow policies: prefix | guidance_vjp | guidance_direct
operator:
  type: SimOperator
  task: lift_cube
  sim:
    state_latency_s: 0.002
    camera_latency_s: 0.03
    jitter_s: 0.004
inference:
  postprocess: null       # delta-EEF actions: no joint trajectory to smooth
