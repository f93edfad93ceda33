name: harsh
description: >-
  Thesis 4.4.2 / Figure 4.12 - `disturbed` (same 80 s path, same step times) with harsher
  disturbances: four times the force steps on x and y, twice on z, i.e. 2 N on x and y and
  1 N on z. The forces below are the `disturbed` ones (0.5 N); the factors are applied by
  `extra.disturbance_scale` (sim/runner.py), so the profile stays in one place to compare.
  Thesis: the linear H-infinity controller diverges at the first step, NLLS still tracks.
duration: 85.0            # s
controller: nlls
load: hanging
reference:
  type: waypoints
  psi: 0.0
  yaw: fixed
  points: [[0, 0, 0], [2, 0, 1], [2, 2, 1], [0, 2, 2], [0, 0, 1], [0, 0, 0]]   # m, relative to the start
  durations: [16, 16, 16, 16, 16]                                             # s per leg (80 s)
disturbances:             # N before scaling (x4 on x and y, x2 on z => 2 N, 2 N, 1 N)
  - {axis: x, start: 10.0, end: 30.0, force: 0.5}
  - {axis: y, start: 20.0, end: 45.0, force: -0.5}
  - {axis: z, start: 35.0, end: 55.0, force: 0.5}
  - {axis: x, start: 50.0, end: 70.0, force: -0.5}
  - {axis: y, start: 60.0, end: 75.0, force: 0.5}
extra:
  disturbance_scale: {x: 4, y: 4, z: 2}
