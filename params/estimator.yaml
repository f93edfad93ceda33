# Position/velocity estimator: gain-constrained Kalman filter (LKFUI) of chapter 5.
# Source: Almeida Neto (UFMG 2014), sections 5.3-5.5; Teixeira et al. (2008) gain (5.29)-(5.33).
# State x = [x, y, z, xdot, ydot, zdot] in world ENU (z up), SI units. C = I_6 (5.7).
# Any key can be overridden per run without editing this file: `--set estimator.filter=lkf`.
# Derived, not restated here (docs/configuration.md): tau_s = 1 / autopilot.rate_hz (5.37, never set);
# unless set here or by --set: gps_period_s = 1 / gps.rate_hz (T_s, section 5.2), r_diag = the squared
# 1-sigma of the 3-sigma figures of sensors.yaml (5.26; 0.5 m, 0.0333 m/s in section 5.5),
# mass_kg = m1 + .. + m4 and gravity_m_s2 = g of vehicle.yaml (G of 5.7).

filter: lkfui            # lkfui: constrained gain (5.33) with E = C Gbar, F = Gbar; lkf: classic Kalman gain (5.32)
g_matrix: Ts             # Ts: Gbar of (5.8) over the GPS interval in E_k, F_k, (5.36); tau_s: literal G of (5.7) (biased, for comparison only)
q_diag: [1.0e-3, 1.0e-3, 1.0e-3, 2.0e-3, 2.0e-3, 2.0e-3]   # m^2, (m/s)^2, the thesis's Q (5.38), added once per GPS period (5.25): the classic KF's; the LKFUI's with q_model: diag
q_model: white_force     # LKFUI's Q. white_force: the covariance that a white force of force_sigma_n per tau_s step adds over one T_s
                         # (lkfui.white_force_q; derived in autopilot/estimation/README.md). diag: diag(q_diag), the thesis's tuning
                         # (reproduce the thesis with --set estimator.q_model=diag).
force_sigma_n: 0.5       # N, 1-sigma per axis: the 1/3 N known-force noise (section 5.5) and the model error (up to 0.34 N, y,
                         # measured on `gps` by benchmarks/bench_estimator_seeds.py) in quadrature, 0.47 N, rounded up
p0_diag: [1.0, 1.0, 1.0, 0.1, 0.1, 0.1]                    # m^2, (m/s)^2, initial covariance P_0|0 (section 5.2, "initialization")
d0: [0.0, 0.0, 0.0]      # N, initial disturbance estimate d_0|0 (section 5.2)
gap_factor: 1.5          # 1, status.predicting_through_gap once the last fix is older than gap_factor * T_s
history_s: 1.0           # s, how far back a late fix can be re-assimilated by replay; older ones are rejected
gap_disturbance_window_s: 1.0  # s, through a gap (beyond the first T_s) the mean of d_hat over this window replaces the single-fix d_hat in (5.37)
