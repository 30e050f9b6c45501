# Suite: spatial: put the red cube on the plate.
type: TabletopTask
name: cube_on_plate
suite: spatial
description: Put the red cube on the white plate.
instructions: [put the red cube on the plate, place the red cube on the plate]
horizon: 200
regions:
  pick: {x: [-0.08, 0.08], y: [-0.2, -0.04]}
  place: {x: [-0.06, 0.08], y: [0.08, 0.2]}
objects:
  - {name: cube, shape: box, size: [0.02, 0.02, 0.02], rgba: [0.85, 0.12, 0.1, 1], region: pick}
fixtures:
  - {name: plate, kind: plate, size: [0.08, 0.012, 0], region: place}
goal:
  - {predicate: On, object: cube, target: plate}
expert:
  - {kind: pick_place, object: cube, target: plate}
