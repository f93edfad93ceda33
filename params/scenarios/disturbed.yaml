name: disturbed
description: >-
  The chapter-3/4.4.2 robustness path (Figure 3.4 is lost, so this profile is ours and fixed):
  an 80 s tour through five waypoints at psi = 0 with force steps of 0.5 N on x, y and z at
  the vehicle's geometric centre. Combine with --set uncertainty=0.3 for the +-30 % runs.
duration: 85.0            # s
controller: nlls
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
