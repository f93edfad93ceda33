# Preset `realistic`: the sensor noise and actuator dynamics of a real vehicle of this size.
# `--preset realistic` in tiltrotor sim, sweep, sitl, launch and config show; an explicit --set wins.
# The thesis's scenarios keep the ideal actuators and noise-free sensors (params/vehicle.yaml, params/sitl.yaml).
# Noise is white, Gaussian, drawn per 100 Hz frame (sitl/vehicle.py); 1 sigma.

# ---- IMU / AHRS ----
sitl.attitude_sigma_rad: 1.75e-3
# 0.1 deg. MPU-6000 datasheet (PS-MPU-6000A-00 rev 3.4, 6.2): accelerometer noise 400 ug/sqrt(Hz); through an
# AHRS's ~1 Hz accelerometer crossover (noise bandwidth 1.57 Hz) that is 0.5 mg = 0.03 deg of tilt jitter, plus the
# gyro's 0.005 deg/s/sqrt(Hz) integrated (0.004 deg); taken x3 for in-flight vibration (our assumption) -> 0.1 deg.
sitl.gyro_sigma_rad_s: 8.7e-4
# 0.05 deg/s. MPU-6000 datasheet 6.1: gyroscope total RMS noise 0.05 deg/s-rms at DLPFCFG=2 (100 Hz), the low-pass
# that matches our 100 Hz frame (rate noise spectral density 0.005 deg/s/sqrt(Hz)).

# ---- tilt-servo and load-angle encoders ----
sitl.servo_sigma_rad: 1.05e-3
# 0.06 deg. ams AS5048A/B datasheet (14-bit magnetic rotary encoder, 0.0219 deg/LSB): sensor output noise
# 0.06 deg rms (2.73 LSB, max).
sitl.servo_rate_sigma_rad_s: 0.148
# The rate as the first difference of that encoder at 100 Hz: sqrt(2) * 1.05e-3 rad / 0.01 s.
sitl.load_sigma_rad: 1.05e-3
# The same AS5048 on each axis of the load's hinge (the thesis does not say how gamma is measured).
sitl.load_rate_sigma_rad_s: 0.148
# First difference at 100 Hz, as the servo rate.

# ---- actuators (dynamics/actuators.py) ----
vehicle.rotor_time_constant: 0.03
# 30 ms. PX4's Gazebo motor model for the Iris (10-inch propellers, ~8.5 N per rotor) uses timeConstantUp 0.0125 s
# and timeConstantDown 0.025 s; this vehicle's rotors give up to 17 N (params/vehicle.yaml thrust_max), larger
# propellers spin up slower: 30 ms, the figure of issue 12 (first-order thrust lag, the same constant up and down).
vehicle.thrust_slew_rate: 170.0
# N/s: the full 0-17 N range in no less than 0.1 s (ESC/motor current limit; our assumption). It binds only on steps
# above S * tau = 5.1 N; ArduPilot's MOT_SLEW_UP_TIME / PX4's MOT_SLEW_MAX are the autopilot-side counterpart
# (default 0, off).
vehicle.servo_speed_max: 4.363
# rad/s = 60 deg / 0.24 s: ArduPilot SITL's tilt-servo rate (libraries/SITL/SIM_Motor.h, servo_rate = 0.24,
# "seconds per 60 degrees"), the no-load speed of a standard hobby servo at 4.8 V.
