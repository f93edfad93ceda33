name: square
description: >-
  Thesis 4.4.1 - a 2.5 m square, 5 s per side, yaw along the path turning smoothly at the
  corners, load released from gamma_1 = gamma_2 = pi/10, no disturbance.
duration: 25.0            # s (20 s of square and 5 s of hold at the start point)
controller: nlls
load: hanging
initial: {gamma_1: 0.3141592653589793, gamma_2: 0.3141592653589793}   # rad, pi/10
reference: {type: square, side: 2.5, segment_time: 5.0, yaw: along_path, turn_time: 1.0}
