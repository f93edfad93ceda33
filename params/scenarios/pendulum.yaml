name: pendulum
description: >-
  Thesis 4.4.3 - an inverted pendulum (l = 2 m) balanced above the vehicle, gamma_1(0) = pi,
  while the vehicle flies a straight line at 5 cm/s on x, y and z with psi = 0.
duration: 40.0            # s
controller: pendulum
vehicle: {l: 2.0}         # m
load: upright
reference: {type: line, velocity: [0.05, 0.05, 0.05], motion_time: 60.0, ramp_time: 2.0, psi: 0.0}   # ramps up over 2 s, never down within the run
