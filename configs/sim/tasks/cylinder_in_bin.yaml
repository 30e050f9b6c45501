# Suite: object: three different objects; the instruction names the green cylinder.
type: TabletopTask
name: cylinder_in_bin
suite: object
description: Among a cube, a ball and a cylinder, put the green cylinder in the bin.
instructions: [put the green cylinder in the bin, pick up the green cylinder and drop it in the bin]
horizon: 280
regions:
  objects: {x: [-0.1, 0.1], y: [-0.02, 0.22]}
  bin: {x: [-0.04, 0.06], y: [-0.2, -0.12]}
objects:
  - {name: cylinder, shape: cylinder, size: [0.02, 0.03, 0], rgba: [0.15, 0.7, 0.2, 1], region: objects, mass: 0.06}
  - {name: cube, shape: box, size: [0.02, 0.02, 0.02], rgba: [0.2, 0.3, 0.85, 1], region: objects}
  - {name: ball, shape: sphere, size: [0.022, 0, 0], rgba: [0.9, 0.5, 0.1, 1], region: objects, mass: 0.04}
fixtures:
  - {name: bin, kind: bin, size: [0.07, 0.07, 0.05], rgba: [0.55, 0.56, 0.6, 1], region: bin}
goal:
  - {predicate: In, object: cylinder, target: bin}
expert:
  - {kind: pick_place, object: cylinder, target: bin}
