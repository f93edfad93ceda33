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

# ---- The plant beyond the thesis's model (the SITL's; controllers never read these) ----
# Tether (dynamics/tether.py): rod = the thesis's massless rigid rod (every thesis scenario flies it);
# cable = massless, inextensible, length l: taut it is exactly the rod's 10-DOF model, slack the load is a free body.
tether: cable
restitution: 0.0            # 1, cable re-tautening: 0 inelastic (the load stops at the cable's length), 1 elastic
load_drag: 0.0              # N s^2/m^2, quadratic air drag on the free load (F = -c |v| v), 0: none
# Ground contact (dynamics/contact.py): flat ground at home altitude (z = 0), penalty normal force with damping,
# Coulomb friction by a stiction anchor per contact point (tangential spring-damper capped at mu F_n).
gear_points: [[0.15, 0.2, -0.15], [0.15, -0.2, -0.15], [-0.15, 0.2, -0.15], [-0.15, -0.2, -0.15]]  # m, skid ends in B
ground_stiffness: 2000.0    # N/m per gear point: 1.9 mm static sink under the vehicle's weight
ground_damping: 10.0        # N s/m per gear point (heave damping ratio 0.18; pitch 0.3, within the RK4 limit at 10 ms)
anchor_stiffness: 1000.0    # N/m per gear point, tangential stiction spring (Drake/MuJoCo-style anchor, no creep)
anchor_damping: 5.0         # N s/m per gear point, tangential damper
load_ground_stiffness: 500.0  # N/m under the load: 1.0 mm sink under m4 g
load_ground_damping: 2.0    # N s/m under the load (damping ratio 0.2)
load_anchor_stiffness: 250.0  # N/m, the load's tangential stiction spring
load_anchor_damping: 1.0    # N s/m, the load's tangential damper
friction_static: 0.8        # 1, Coulomb static coefficient (rubber skid feet on dry ground)
friction_kinetic: 0.6       # 1, Coulomb kinetic coefficient (<= friction_static)
# Actuator dynamics (dynamics/actuators.py); 0 = the thesis's ideal actuators (section 2.6)
rotor_time_constant: 0.0    # s, first-order lag of each rotor's thrust behind its command
thrust_slew_rate: 0.0       # N/s, largest |d f / dt| of a rotor's thrust, 0: unlimited
servo_speed_max: 0.0        # rad/s, tilt-servo no-load speed: torque falls linearly to 0 at it, 0: ideal
