name: square-lkfui
description: >-
  The square mission as the SITL/autopilot pair flies it (missions/square.plan): 2.5 m per side
  at 0.5 m/s, yaw along the path, load hanging at rest, NLLS on the LKFUI with the 10 Hz DGPS,
  the known force taken from the commanded thrusts (no force noise, as in the pair).
duration: 25.0            # s
controller: nlls
estimator: lkfui
force_noise: false
load: hanging
reference: {type: square, side: 2.5, segment_time: 5.0, yaw: along_path, turn_time: 1.0}
