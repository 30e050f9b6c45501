# The dynamic task of the RTC study (docs/rtc.md): the same state-based flow policy on
# cube_on_moving_plate, where the target keeps moving while the policy thinks.
#   fluxvla datagen sim configs/sim/datagen/cube_on_moving_plate_states.yaml
#   fluxvla train configs/flow/flow_state_moving_plate.yaml [--set model.rtc_max_delay=6]
_base_:
  - flow_state_lift_cube.yaml
experiment: flow_state_moving_plate
dataset_root: runs/datasets/sim_cube_on_moving_plate_states
eval:
  tasks: [cube_on_moving_plate]
