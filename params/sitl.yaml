# The SITL process (tiltrotor sitl): link, pacing, spawn and sensor noise.
# port: the UDP port on 127.0.0.1 defaults to mavlink_contract.sim_link.SITL_PORT (--set sitl.port=P)
rate_hz: 100                 # Hz, frame rate: one frame per actuator message (lockstep) or per tick (real time);
                             # must equal autopilot.rate_hz (the cross-file check refuses otherwise)
substep: 0.01                # s, RK4 substep of the plant (capped at the control period)
spawn: ground                # ground: landed and disarmed at home, the load on the ground beside the gear, cable slack;
                             # air: in hover at spawn_altitude_m (every thesis scenario)
spawn_altitude_m: 10.0       # m above home, with spawn: air
spawn_load_offset_m: [0.0, 0.0]   # m, spawn: ground: where the load lies (x, y) relative to the point under the hinge
crash_touchdown_speed_m_s: 1.5    # m/s, a gear point touching down faster than this is a crash (a landing is not)
crash_tilt_deg: 60.0         # deg, tilt beyond this while on the ground is a crash (tipped over)
uncertainty: 0.0             # 1, true masses and inertias drawn within +-this fraction of nominal (3.4, 4.4.2)
seed: 0                      # seed of the parameter draw, the DGPS and the sensor noise (--seed)
silent_hold_s: 0.5           # s, real time: hold the last command this long when the autopilot is silent, then zero thrust
peer_timeout_s: 2.0          # s without any message from the autopilot: report it and stop
lockstep_speedup: 0          # 1, lockstep: at most this many simulated s per wall s (0: as fast as the autopilot
                             # answers); e.g. 10 for a ground station watching (ArduPilot SIM_SPEEDUP)
send_truth: true             # also send the true state (DEBUG_FLOAT_ARRAY "truth") for the truth-passthrough estimator
attitude_sigma_rad: 0.0      # rad, 1-sigma white noise on roll, pitch, yaw
gyro_sigma_rad_s: 0.0        # rad/s, 1-sigma white noise on the body rates
servo_sigma_rad: 0.0         # rad, 1-sigma noise on the tilt-servo angles alpha_R, alpha_L
servo_rate_sigma_rad_s: 0.0  # rad/s, 1-sigma noise on the tilt-servo rates
load_sigma_rad: 0.0          # rad, 1-sigma noise on the load angles gamma_1, gamma_2
load_rate_sigma_rad_s: 0.0   # rad/s, 1-sigma noise on the load-angle rates
