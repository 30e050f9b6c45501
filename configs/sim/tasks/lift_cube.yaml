# Suite: spatial (the easiest task): lift the red cube 5 cm off the table.
type: TabletopTask
name: lift_cube
suite: spatial
description: Pick up the red cube.
instructions: [pick up the red cube, lift the red cube]
horizon: 120
regions:
  center: {x: [-0.08, 0.08], y: [-0.12, 0.12]}
objects:
  - {name: cube, shape: box, size: [0.02, 0.02, 0.02], rgba: [0.85, 0.12, 0.1, 1], region: center,
     palette: [[0.85, 0.12, 0.1, 1], [0.9, 0.25, 0.2, 1], [0.7, 0.05, 0.1, 1]]}
goal:
  - {predicate: Lifted, object: cube}
expert:
  - {kind: lift, object: cube}
