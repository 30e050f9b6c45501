# Suite: spatial: two identical cubes; the instruction names the one on the left (larger y, as
# seen from the agent-view camera) and only that one counts.
type: TabletopTask
name: left_cube_on_plate
suite: spatial
description: Two identical cubes; put the left one on the plate.
instructions: [put the cube on the left on the plate, place the left cube on the plate]
horizon: 220
regions:
  left: {x: [-0.1, 0.02], y: [0.1, 0.2]}
  right: {x: [-0.1, 0.02], y: [-0.2, -0.1]}
  plate: {x: [0.08, 0.14], y: [-0.05, 0.05]}
objects:
  - {name: cube_left, shape: box, size: [0.02, 0.02, 0.02], rgba: [0.9, 0.7, 0.1, 1], region: left}
  - {name: cube_right, shape: box, size: [0.02, 0.02, 0.02], rgba: [0.9, 0.7, 0.1, 1], region: right}
fixtures:
  - {name: plate, kind: plate, size: [0.08, 0.012, 0], region: plate}
goal:
  - {predicate: On, object: cube_left, target: plate}
expert:
  - {kind: pick_place, object: cube_left, target: plate}
