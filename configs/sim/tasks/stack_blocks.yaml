# Suite: goal: stack the red block on the blue block.
type: TabletopTask
name: stack_blocks
suite: goal
description: Stack the red block on top of the blue block.
instructions: [stack the red block on the blue block, put the red block on top of the blue block]
horizon: 220
regions:
  red: {x: [-0.08, 0.08], y: [0.06, 0.2]}
  blue: {x: [-0.06, 0.08], y: [-0.18, -0.04]}
objects:
  - {name: red_block, shape: box, size: [0.02, 0.02, 0.02], rgba: [0.85, 0.12, 0.1, 1], region: red}
  - {name: blue_block, shape: box, size: [0.025, 0.025, 0.025], rgba: [0.15, 0.3, 0.85, 1], region: blue, mass: 0.1}
goal:
  - {predicate: On, object: red_block, target: blue_block}
expert:
  - {kind: pick_place, object: red_block, target: blue_block}
