# Nonlinear cascade controllers (thesis chapter 4). Errors e = x - x_ref, so gains are negative.
# Units: SI; kp in 1/s^2, kd in 1/s, ki in 1/s^3 for the acceleration-level laws (4.35)-(4.36).

# The control rate (zero-order hold on the actuators) is autopilot.rate_hz (params/autopilot.yaml).
default_gain_set: default    # gain set used unless --gains names another

defaults:
  max_tilt: 0.7              # rad, |phi_ref|, |theta_ref| limit of level 3 (on top of sigma of 4.47)
  thrust_floor: 0.5          # N, floor of the thrusts used as divisors in (4.48), (4.49), (4.61), (4.64)
  integrator_limit: 5.0      # clamp on every integral state (anti-windup), in error units x s
  level3_solution: 2         # 1: (4.59)-(4.61), psi near 0 only; 2: (4.62)-(4.64), exact inverse, any yaw
  thrust_filter_tau: 0.05    # s, low-pass on the thrust memory used as divisor (0: last applied thrust)
  level2_inertia: free_load  # locked: J of (2.35) with the load rigidly attached (thesis, 4.39);
                             # free_load: attitude inertia with the load hinge free (Schur complement)

gain_sets:
  # Tables 4.2 (whole cascade), 4.3 (NLLS) and 4.4 (inverted pendulum) as printed, except
  # the NLLS load-velocity gains whose sign is flipped (model notes: as printed they anti-damp
  # the swing, load modes +1.02 +- 4.11j). Tuned in continuous time: fly them at 1 kHz.
  thesis:
    max_tilt: 1.5707963267948966     # rad, sigma of (4.47) only
    thrust_filter_tau: 0.0           # s, divisors use the last applied thrust
    level2_inertia: locked           # the thesis's reduced model (4.39)
    inner:
      z:     {kp: -145.3474, ki: -321.0882, kd: -21.2709}      # Table 4.2
      phi:   {kp: -307.6781, kd: -35.2992}
      theta: {kp: -119.6486, kd: -21.9717}
      psi:   {kp: -69.4846, ki: -101.4744, kd: -15.0122}
      alpha: {kp: -3310.6447, kd: -125.4249}
    nlpt:
      x: {kp: -2.8353, ki: -0.8820, kd: -2.9561}                # Table 4.2
      y: {kp: -2.8353, ki: -0.8820, kd: -2.9561}
    nlls:
      x: {kp: -4.5271, ki: -1.8246, kd: -3.7051}                # Table 4.3
      y: {kp: -4.5271, ki: -1.8246, kd: -3.7051}
      load: {kp: 2.4808, ki: 1.5201}                            # Table 4.3, sign flipped (model notes)
    nlsd:                        # not in the thesis: the default set's NLSD outer loop (designed at 100 Hz);
                                 # with these inner loops: ZOH damping 0.124 at 1 kHz, square MSE x 1.89e-3
      x: {kp: -4.02926, ki: -1.20449, kd: -2.90529}
      y: {kp: -4.02926, ki: -1.20449, kd: -2.90529}
      swing: {kp: 4.53151, kd: 1.87360}
      accel_limit: 2.0
    pendulum:
      x: {kp: -0.0315}                                          # Table 4.4, (4.90)
      y: {kp: -0.0315}
      d: {kp: -15.0041, ki: -11.2467, kd: -6.6966}              # Table 4.4, (4.85)-(4.86)
  # Designed for 100 Hz with a zero-order hold by scripts/design_cascade_gains.py (loop poles
  # placed from scripts/cascade_design_100hz.json). Exact ZOH closed-loop poles at hover: every
  # pole has damping >= 0.36 (NLPT, except its two friction-damped load-swing pairs, which
  # NLPT does not feed back), >= 0.36 (NLLS) and >= 0.30 (PENDULUM, l = 2 m): see
  # `tiltrotor poles --controller C`.
  # Designed for 100 Hz with a zero-order hold by scripts/design_cascade_gains.py (loop poles
  # placed from scripts/cascade_design_100hz.json). Exact ZOH closed-loop poles at hover: every
  # pole has damping >= 0.32 (NLPT: all but its two load-swing pairs, which NLPT does not feed
  # back and which keep their friction damping), >= 0.32 (NLLS), >= 0.30 (PENDULUM, l = 2 m):
  # see `tiltrotor poles --controller C`.
  default:
    inner:
      z: {kp: -61.92, ki: -86.4, kd: -13.2}
      phi: {kp: -329.528, kd: -39.5233}
      theta: {kp: -244.108, kd: -19.1435}
      psi: {kp: -5.78968, ki: -3.20466, kd: -3.03155}
      alpha: {kp: -394.601, kd: -39.7292}
    nlpt:
      x: {kp: -1.47912, ki: -0.39353, kd: -1.62935}
      y: {kp: -1.47912, ki: -0.39353, kd: -1.62935}
    nlls:
      x: {kp: -1.4145, ki: -0.401, kd: -1.43156}
      y: {kp: -1.4145, ki: -0.401, kd: -1.43156}
      load: {kp: 2.26181, ki: 1.00193}
    # NLSD (this project, not the thesis): NLPT plus load-swing damping about the swing the reference
    # drives, d_ref (cascade.reference_load_offset). Pole placement of the design model
    # (autopilot/control/swing_damping.py) at -0.4, -1.2 +- 1.2j, -2 +- 3j, refined on the exact 100 Hz
    # ZOH loop at hover by swing_damping.design_gains (kp <= -4, poles below 15 rad/s left of -0.35):
    # smallest damping 0.273 (`tiltrotor poles --controller nlsd`).
    nlsd:
      x: {kp: -4.02926, ki: -1.20449, kd: -2.90529}   # 1/s^2, 1/s^3, 1/s on e = x - x_ref
      y: {kp: -4.02926, ki: -1.20449, kd: -2.90529}
      swing: {kp: 4.53151, kd: 1.87360}               # 1/s^2 on d - d_ref (m), 1/s on d_dot - d_dot_ref (m/s)
      accel_limit: 2.0   # m/s^2, bound on |feedback part of v|: keeps `recover` (q0 at pi/4) upright; 3 flips it
    pendulum:
      x: {kp: -0.101954, kd: -0.463659}
      y: {kp: -0.101954, kd: -0.463659}
      d: {kp: 20.6767, ki: 17.6283, kd: 7.21659}
      inner:                     # the pendulum (l = 2 m) flies its own inner loops
        z: {kp: -61.92, ki: -86.4, kd: -13.2}
        phi: {kp: -153.553, kd: -10.4147}
        theta: {kp: -260.942, kd: -17.8795}
        psi: {kp: -4.30961, ki: -2.45027, kd: -2.04594}
        alpha: {kp: -557.606, kd: -47.227}
  # Flying on the LKFUI estimate (thesis 5.5): the default set with the more conservative
  # translational gains of Table 5.1 (its third row, printed "y", is z), so the z loop does
  # not chase the noise of the 10 Hz DGPS estimate.
  gps:
    base: default
    inner:
      z: {kp: -2.9256, ki: -0.9479, kd: -2.9782}               # Table 5.1
    nlsd:                        # softer on the estimate: design-model placement -0.3, -0.9 +- 0.9j, -2 +- 3j
      x: {kp: -1.52371, ki: -0.32202, kd: -1.80910}             # (swing_damping.pole_placement, not refined)
      y: {kp: -1.52371, ki: -0.32202, kd: -1.80910}
      swing: {kp: 1.69265, kd: 3.89090}
