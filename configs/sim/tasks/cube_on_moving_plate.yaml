# Suite: dynamic: the plate slides back and forth (5 cm amplitude, 4 s period): the policy must
# place on a moving target (for Real-Time Chunking studies).
type: TabletopTask
name: cube_on_moving_plate
suite: dynamic
description: Put the red cube on a plate that slides back and forth.
instructions: [put the red cube on the moving plate]
horizon: 240
regions:
  pick: {x: [-0.08, 0.06], y: [-0.2, -0.08]}
  place: {x: [0.02, 0.1], y: [0.1, 0.14]}
objects:
  - {name: cube, shape: box, size: [0.02, 0.02, 0.02], rgba: [0.85, 0.12, 0.1, 1], region: pick}
fixtures:
  - {name: plate, kind: plate, size: [0.08, 0.012, 0], region: place, motion: {axis: [1, 0, 0], amplitude: 0.05, period_s: 4.0}}
goal:
  - {predicate: On, object: cube, target: plate}
expert:
  - {kind: pick_place, object: cube, target: plate}
