# Suite: goal: open the drawer (articulated fixture on a slide joint).
type: TabletopTask
name: open_drawer
suite: goal
description: Pull the drawer open by its handle.
instructions: [open the drawer, pull the drawer open]
horizon: 200
regions:
  drawer: {x: [0.12, 0.18], y: [-0.08, 0.08]}
fixtures:
  - {name: drawer, kind: drawer, size: [0.1, 0.12, 0.06], rgba: [0.55, 0.4, 0.3, 1], region: drawer}
goal:
  - {predicate: Open, object: drawer/slide}
expert:
  - {kind: open_drawer, object: drawer}
