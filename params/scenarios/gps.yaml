name: gps
description: >-
  Thesis 5.5 - NLLS on the LKFUI estimate: 10 Hz DGPS (3 sigma 1.5 m, 0.1 m/s), 1 N (3 sigma)
  noise on the known force, the disturbed path and its force steps (Figure 5.1 is lost; the
  profile of the `disturbed` scenario is used).
duration: 85.0            # s
controller: nlls
estimator: lkfui
gains: gps                # default gains with the z loop of Table 5.1
load: hanging
reference:
  type: waypoints
  psi: 0.0
  yaw: fixed
  points: [[0, 0, 0], [2, 0, 1], [2, 2, 1], [0, 2, 2], [0, 0, 1], [0, 0, 0]]   # m, relative to the start
  durations: [16, 16, 16, 16, 16]                                             # s per leg (80 s)
disturbances:             # N, world axes, steps at the origin of B
  - {axis: x, start: 10.0, end: 30.0, force: 0.5}
  - {axis: y, start: 20.0, end: 45.0, force: -0.5}
  - {axis: z, start: 35.0, end: 55.0, force: 0.5}
  - {axis: x, start: 50.0, end: 70.0, force: -0.5}
  - {axis: y, start: 60.0, end: 75.0, force: 0.5}
