# Suite: spatial: put the red cube in the bin.
type: TabletopTask
name: cube_in_bin
suite: spatial
description: Put the red cube into the grey bin.
instructions: [put the red cube in the bin, drop the red cube into the bin]
horizon: 200
regions:
  pick: {x: [-0.08, 0.08], y: [0.04, 0.2]}
  bin: {x: [-0.04, 0.06], y: [-0.2, -0.1]}
objects:
  - {name: cube, shape: box, size: [0.02, 0.02, 0.02], rgba: [0.85, 0.12, 0.1, 1], region: pick}
fixtures:
  - {name: bin, kind: bin, size: [0.07, 0.07, 0.05], rgba: [0.55, 0.56, 0.6, 1], region: bin}
goal:
  - {predicate: In, object: cube, target: bin}
expert:
  - {kind: pick_place, object: cube, target: bin}
