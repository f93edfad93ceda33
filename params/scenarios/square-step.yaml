name: square-step
description: The thesis square with yaw stepping by pi/2 at each corner (as the thesis's MSE_psi suggests).
duration: 25.0            # s
controller: nlls
load: hanging
initial: {gamma_1: 0.3141592653589793, gamma_2: 0.3141592653589793}   # rad, pi/10
reference: {type: square, side: 2.5, segment_time: 5.0, yaw: step}
