# Suite: long (two steps): both cubes into the bin, the red one first.
type: TabletopTask
name: two_cubes_in_bin
suite: long
description: Put the red cube and then the blue cube into the bin.
instructions: [put the red cube and the blue cube in the bin, put both cubes in the bin]
horizon: 450
regions:
  cubes: {x: [-0.1, 0.08], y: [0.02, 0.22]}
  bin: {x: [-0.04, 0.06], y: [-0.2, -0.12]}
objects:
  - {name: red_cube, shape: box, size: [0.02, 0.02, 0.02], rgba: [0.85, 0.12, 0.1, 1], region: cubes}
  - {name: blue_cube, shape: box, size: [0.02, 0.02, 0.02], rgba: [0.15, 0.3, 0.85, 1], region: cubes}
fixtures:
  - {name: bin, kind: bin, size: [0.075, 0.075, 0.05], rgba: [0.55, 0.56, 0.6, 1], region: bin}
goal:
  - {predicate: In, object: red_cube, target: bin}
  - {predicate: In, object: blue_cube, target: bin}
expert:
  - {kind: pick_place, object: red_cube, target: bin, offset: [0, 0.035]}
  - {kind: pick_place, object: blue_cube, target: bin, offset: [0, -0.035]}
