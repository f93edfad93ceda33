# How does the load swing grow with the cable length? NLPT (path tracking, the load free) against NLLS (load
# swing damped) on the thesis square, rod length l (2.1) from 0.25 m to 2 m. Plant and model share l (nominal
# plant, true state: one seed is the whole story). `tiltrotor campaign run cable-length`; docs/campaigns.md.
name: cable-length
description: Load swing and tracking against the rod length l, NLPT vs NLLS, thesis square.
scenario: square
controller: [nlpt, nlls]
design: grid
factors:
  vehicle.l: {range: [0.25, 2.0], steps: 8}     # m: 0.25, 0.5, ..., 2.0
seeds: 1                        # the flight is deterministic (nominal plant, true state): one seed
