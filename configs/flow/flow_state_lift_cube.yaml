# State-based flow-matching policy for the controlled RTC study (docs/rtc.md): FlowMatchingPolicy
# on the robot state joined with the cube's pose, H = 16, trained on scripted-expert demos.
# `--set model.rtc_max_delay=6` trains the training-time RTC variant (delays drawn in [0, 6)).
#   fluxvla datagen sim configs/sim/datagen/lift_cube_states.yaml
#   fluxvla train configs/flow/flow_state_lift_cube.yaml
_base_:
  - ../mlp/mlp_state_lift_cube.yaml
experiment: flow_state_lift_cube
action_horizon: 16
model:
  _delete_: true
  type: FlowMatchingPolicy
  width: 128
  head: {type: CrossAttentionFlowHead, depth: 2, heads: 4, time_conditioning: add}
  convention: pi0
  num_steps: 10
  rtc_max_delay: 0
train:
  max_steps: 4000
  eval_after_train: false
eval:
  execute_steps: 8
