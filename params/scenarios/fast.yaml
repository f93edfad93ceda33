name: fast
description: >-
  Thesis 4.4.2 / Figure 4.11 - the `disturbed` path flown in 60 s instead of 80 s (legs of 12 s
  instead of 16 s, so speeds and accelerations are 4/3 and 16/9 of `disturbed`). The same 0.5 N
  force steps, their start and end times scaled by 60/80 so they hit the same points of the path.
  Thesis: the linear controller diverges at the start, NLLS flies the whole path.
duration: 65.0            # s
controller: nlls
load: hanging
reference:
  type: waypoints
  psi: 0.0
  yaw: fixed
  points: [[0, 0, 0], [2, 0, 1], [2, 2, 1], [0, 2, 2], [0, 0, 1], [0, 0, 0]]   # m, relative to the start
  durations: [12, 12, 12, 12, 12]                                             # s per leg (60 s)
disturbances:             # N, world axes, steps at the origin of B; times = disturbed.yaml x 0.75
  - {axis: x, start: 7.5, end: 22.5, force: 0.5}
  - {axis: y, start: 15.0, end: 33.75, force: -0.5}
  - {axis: z, start: 26.25, end: 41.25, force: 0.5}
  - {axis: x, start: 37.5, end: 52.5, force: -0.5}
  - {axis: y, start: 45.0, end: 56.25, force: 0.5}
