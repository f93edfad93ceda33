# Emulated sensors: DGPS receiver and known-force noise of the LKFUI study.
# Source: Almeida Neto (UFMG 2014), section 5.5 (Novatel OEMStar in DGPS mode, footnote 2).
# Frames: world ENU (z up) around home. SI units. Noise is white Gaussian, independent per axis.
# Any key can be overridden per run without editing this file: `--set gps.latency_s=0.05` (namespace gps).

rate_hz: 10.0             # Hz, GPS fix rate (T_s = 0.1 s, section 5.5)
pos_sigma3_m: 1.5         # m, position noise 3-sigma per ENU axis (section 5.5)
vel_sigma3_m_s: 0.1       # m/s, velocity noise 3-sigma per ENU axis (section 5.5)
force_sigma3_n: 1.0       # N, known-force (T_x, T_y, T_z) noise 3-sigma per axis (section 5.5)
latency_s: 0.0            # s, delay from time of validity to delivery (thesis: none; not in section 5.5)
dropout_prob: 0.0         # 1, probability that a fix is lost, independent per fix (thesis: none)
outages: []               # s, scheduled outage windows [[t0, t1], ...] in sim time, closed intervals (none in thesis)
home_lat_deg: -19.8690    # deg, WGS-84 latitude of home, UFMG campus, Belo Horizonte (author's university)
home_lon_deg: -43.9650    # deg, WGS-84 longitude of home, UFMG campus
home_alt_m: 800.0         # m, height of home above the WGS-84 ellipsoid (approx. campus elevation)
satellites: 12            # 1, satellites visible reported in each fix (assumed; not given in thesis)
baro_sigma3_m: 0.3        # m, barometer height noise 3-sigma, each frame (MS5611-class, 0.012 mbar RMS = 0.1 m; not in thesis)
