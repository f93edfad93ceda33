# The thesis's robustness Monte Carlo (sections 3.4, 4.4.2): NLLS flies the square of 4.4.1 on a plant whose
# masses and inertias are drawn within +-30 % of nominal (sitl.uncertainty), one draw per seed, 100 seeds.
# The autopilot keeps the nominal model. `tiltrotor campaign run montecarlo-nlls`; docs/campaigns.md.
name: montecarlo-nlls
description: NLLS on the thesis square, masses and inertias drawn within +-30 %, 100 seeded draws.
scenario: square
controller: nlls
set:
  sitl.uncertainty: 0.3          # +-30 % uniform draw of every mass and inertia (seeded per flight)
seeds: 100
