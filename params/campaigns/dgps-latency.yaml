# How do the LKFUI (chapter 5) and the plain Kalman filter degrade with DGPS latency? NLLS on the estimate,
# the disturbed gps scenario of section 5.5 (10 Hz fixes, 0.5 N force steps), fix latency 0 to 200 ms.
# The filters are not told the latency. `tiltrotor campaign run dgps-latency`; docs/campaigns.md.
name: dgps-latency
description: LKFUI vs KF under DGPS fix latency 0-200 ms, NLLS on the estimate, gps scenario.
scenario: gps
controller: nlls
estimator: [lkfui, kf]
design: grid
factors:
  gps.latency_s: {range: [0.0, 0.2], steps: 9}  # s: 0, 25, ..., 200 ms
seeds: 3
