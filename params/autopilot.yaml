# The autopilot process (tiltrotor autopilot): link, estimator, failsafes, mission defaults.
rate_hz: 100                   # Hz, control loop (real time: absolute deadlines; lockstep: one step per sensor frame);
                               # the one home of the control rate (the estimator's tau_s is 1 / rate_hz)
# sitl_port: the SITL's UDP port on 127.0.0.1 defaults to mavlink_contract.sim_link.SITL_PORT
sysid: 1                       # MAVLink system id
compid: 1                      # MAVLink component id (MAV_COMP_ID_AUTOPILOT1)
mode: NLLS                     # control law at start: NLPT, NLLS, PENDULUM, NLSD, DSTABLE or HINF
gains: default                 # cascade gain set of params/controllers.yaml
estimator: lkfui               # lkfui, kf, or truth (true state from the SITL, for research)
dstable_gains: params/gains_dstable_a1_c40_r80.yaml  # DSTABLE mode: alpha 1, cone 40 deg, disk 80 (the thesis-region
                                                  # gains, 435 N/m, turn the LKFUI noise into thrust beyond the
                                                  # limits and crash within 1 s; they fly with --estimator truth)
hinf_gains: params/gains_hinf_a1_c40_r20.yaml     # HINF mode: the thesis-region H-inf gain is unstable under a
                                                  # 100 Hz hold (|z| = 1.66) and the r = 40 variant (447 N/m)
                                                  # crashes on the LKFUI noise; this one (alpha 1, cone 40 deg,
                                                  # disk 20, 56 N/m) flies the pair (docs/linear_results.md)
gps_hold_s: 1.0                # s without a DGPS fix: hold on the estimate and warn
gps_descend_s: 5.0             # s without a DGPS fix: descend slowly
descend_rate_m_s: 0.3          # m/s, failsafe descent rate
sitl_silent_s: 0.5             # s without a sensor frame: stop commanding and warn
mission_speed_m_s: 0.5         # m/s, default speed along mission legs (DO_CHANGE_SPEED changes it)
acceptance_radius_m: 0.3       # m, default waypoint acceptance radius (param2 = 0)
turn_time_s: 1.0               # s, yaw turn at a corner with yaw along the path
rtl_altitude_m: 10.0           # m above home for NAV_RETURN_TO_LAUNCH
landed_height_m: 0.5           # m above home: a first position estimate below it is a landed start (disarmed until
                               # armed); above it the vehicle is flying (spawn: air) and starts armed
servo_hold_kp: 0.05            # N m/rad: disarmed, the motors stop but the tilt servos stay powered and hold
servo_hold_kd: 0.0037          # N m s/rad   alpha = 0 (critically damped for the 7e-5 kg m^2 rotor group, 27 rad/s)
