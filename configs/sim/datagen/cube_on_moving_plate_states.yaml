# State-only demonstrations of the dynamic task (the plate slides back and forth), for the
# controlled RTC study (docs/rtc.md, configs/flow/flow_state_moving_plate.yaml):
#   build/apps/fluxvla/fluxvla datagen sim configs/sim/datagen/cube_on_moving_plate_states.yaml
datagen:
  tasks: [../tasks/cube_on_moving_plate.yaml]
  episodes: 200
  workers: 2
  out: runs/datasets/sim_cube_on_moving_plate_states
  cameras: []
  seed: 0
  waypoint_noise: 0.005
  action_noise: 0.05
