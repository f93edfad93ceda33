# Tilt-rotor UAV with suspended load: nominal physical parameters.
# Source: Almeida Neto (UFMG 2014), Table 2.1 and eq. (2.68); actuator limits from section 2.6.
# Frames: world ENU (z up), body FLU (x forward, y left, z up). SI units throughout.
# Any key can be overridden per run without editing this file: `--set vehicle.l=2.0`, `--set vehicle.m4=0.1`.

m1: 1.243                                   # kg, main body (Table 2.1)
m2: 0.150                                   # kg, right rotor group (servo + rotor)
m3: 0.150                                   # kg, left rotor group
m4: 0.050                                   # kg, suspended load
d1: [-6.5e-4, -7.2e-3, -4.6e-2]             # m, B origin -> main-body CoM, in B (Table 2.1)
d2: [1.7e-2, -0.27, 5.1e-2]                 # m, B origin -> right rotor tilt axis / CoM, in B
d3: [1.7e-2, 0.27, 5.1e-2]                  # m, B origin -> left rotor tilt axis / CoM, in B
I1: [0.018891956, 0.005237518, 0.018027985] # kg m^2, main body principal inertia (xx, yy, zz) about its CoM
I2: [0.000077509, 0.000069700, 0.000076109] # kg m^2, right rotor group inertia in frame C2
I3: [0.000077509, 0.000069700, 0.000076109] # kg m^2, left rotor group inertia in frame C3
I4: [0.000002645, 0.000002645, 0.000002645] # kg m^2, load inertia in frame C4
l: 0.5                                      # m, load rod length (massless rigid rod), eq. (2.1)
g: 9.81                                     # m/s^2, gravity (acts along -z world)
k_tau: 1.7e-7                               # N m s^2, rotor drag-torque constant, eq. (2.56)
b: 9.5e-6                                   # N s^2, rotor thrust constant, eq. (2.56)
beta: 0.08726646259971647                   # rad (5 deg), fixed rotor cant about x, eq. (2.53)-(2.54)
mu: [0, 0, 0, 0, 0, 0, 0, 0, 0.005, 0.005]  # N m/(rad/s) (N/(m/s) for x,y,z), viscous friction diag, eq. (2.68)
thrust_min: 0.0                             # N, rotor thrust lower limit (section 2.6)
thrust_max: 17.0                            # N, rotor thrust upper limit
servo_torque_max: 1.0                       # N m, |tau_alpha_R|, |tau_alpha_L| limit
