name: recover
description: >-
  Thesis 4.4.2 - start far from hover, q(0) = [0.5, 0.5, 0.5, pi/4, pi/4, pi/4, pi/4, pi/4, -pi/4, -pi/4],
  and return to hover at the origin.
duration: 20.0            # s
controller: nlls
load: hanging
initial: {x: 0.5, y: 0.5, z: 0.5, phi: 0.7853981633974483, theta: 0.7853981633974483,
          psi: 0.7853981633974483, alpha_R: 0.7853981633974483, alpha_L: 0.7853981633974483,
          gamma_1: -0.7853981633974483, gamma_2: -0.7853981633974483}
reference: {type: hold, psi: 0.0}
