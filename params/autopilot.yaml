# The autopilot process (tiltrotor autopilot): link, estimator, failsafes, mission defaults.
rate_hz: 100                   # Hz, control loop (real time: absolute deadlines; lockstep: one step per sensor frame);
                               # the one home of the control rate (the estimator's tau_s is 1 / rate_hz)
# sitl_port: the SITL's UDP port on 127.0.0.1 defaults to mavlink_contract.sim_link.SITL_PORT
sysid: 1                       # MAVLink system id
compid: 1                      # MAVLink component id (MAV_COMP_ID_AUTOPILOT1)
law: NLLS                      # control law at start: NLPT, NLLS, PENDULUM, NLSD, DSTABLE or HINF (CTL_LAW)
gains: default                 # cascade gain set of params/controllers.yaml
estimator: lkfui               # lkfui, kf, or truth (true state from the SITL, for research)
dstable_gains: params/gains_dstable_a1p5_c40_r60_lkfui.yaml  # DSTABLE mode: the noise-aware sampled-loop design
                                                  # (alpha 1.5, cone 40 deg, disk 60; its 3-sigma thrust response to
                                                  # the LKFUI's error 4.8 N <= 6 N). The thesis-region gains (435 N/m)
                                                  # turn the LKFUI noise into thrust beyond the limits and crash
                                                  # within 1 s; they fly with --estimator truth
hinf_gains: params/gains_hinf_a1_c40_r20_lkfui.yaml  # HINF mode: the noise-aware sampled-loop H-inf design
                                                  # (alpha 1, cone 40 deg, disk 20; ||H||inf 618; its 3-sigma thrust
                                                  # response to the LKFUI's error 3.4 N <= 4 N). The thesis-region
                                                  # H-inf gain is unstable under a 100 Hz hold (|z| = 1.66)
gps_hold_s: 1.0                # s without a DGPS fix: hold on the estimate and warn
gps_land_s: 5.0                # s without a DGPS fix: land where the estimate says the vehicle is
gcs_loss_s: 0.0                # s without a ground-station HEARTBEAT in the air: RTL (0: this failsafe is off)
sitl_silent_s: 0.5             # s without a sensor frame: stop commanding and warn
mission_speed_m_s: 0.5         # m/s, default speed along mission legs (DO_CHANGE_SPEED changes it)
acceptance_radius_m: 0.3       # m, default waypoint acceptance radius (param2 = 0)
turn_time_s: 1.0               # s, yaw turn at a corner with yaw along the path
rtl_altitude_m: 10.0           # m above home for NAV_RETURN_TO_LAUNCH
landed_height_m: 0.5           # m above home: a first position estimate below it is a landed start (disarmed until
                               # armed); above it the vehicle is flying (spawn: air) and starts armed
servo_hold_kp: 0.05            # N m/rad: disarmed, the motors stop but the tilt servos stay powered and hold
servo_hold_kd: 0.0037          # N m s/rad   alpha = 0 (critically damped for the 7e-5 kg m^2 rotor group, 27 rad/s)
# The flight cycle (STANDBY -> TAKEOFF -> ... -> LAND -> STANDBY; autopilot/flight_phases.py). Heights of the load
# come from the nominal model: it hangs l below the hinge, the gear ends 0.15 m below B.
takeoff_altitude_m: 5.0        # m above home: NAV_TAKEOFF without an altitude (NaN) climbs to this (PX4 MIS_TAKEOFF_ALT)
takeoff_speed_m_s: 0.5         # m/s, climb of take-off and RTL (the ground cycle's; PX4 MPC_TKO_SPEED is 1.5)
load_clearance_m: 0.5          # m, the load this far above the ground: where take-off pauses and the landing crawls
swing_settle_deg: 3.0          # deg, take-off pause: swing about hover within this, rates within 3x per second ...
swing_settle_s: 1.0            # s    ... for this long, then climb on
swing_settle_timeout_s: 15.0   # s, take-off pause: climb on after this even unsettled (STATUSTEXT)
land_speed_m_s: 0.5            # m/s, descent down to the crawl height (PX4 MPC_LAND_SPEED 0.7)
land_crawl_speed_m_s: 0.2      # m/s, from the crawl height to touchdown: the load is set down, then the gear (PX4 MPC_LAND_CRWL 0.3)
land_detect_s: 1.0             # s, land detector: its conditions held this long (PX4 LNDMC_TRIG_TIME 1 s)
land_max_speed_m_s: 0.15       # m/s, land detector: vertical speed below this, horizontal below twice it
land_thrust_frac: 0.8          # 1, land detector: commanded thrust below this fraction of the hover thrust without the load
disarm_land_s: 2.0             # s, disarm after touchdown (PX4 COM_DISARM_LAND 2 s)
disarm_preflight_s: 10.0       # s, armed on the ground without a take-off: disarm (PX4 COM_DISARM_PRFLT 10 s)
prearm_max_sigma_m: 0.3        # m, pre-arm: the estimate's largest position sigma (the LKFUI converges to 0.04 m)
prearm_max_tilt_deg: 10.0      # deg, pre-arm: roll and pitch within this
