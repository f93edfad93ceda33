name: ground-cycle
description: >-
  The landed start (issue 12): on the ground, disarmed, with the cable slack and the load lying under the hinge
  for 2 s; armed, climb at 0.5 m/s to 2 m (the load lifts off when the cable comes taut), hover 10 s, descend at
  0.3 m/s to the ground (the load is set down, then the gear), motors off (disarmed) at the end of the descent,
  idle 5 s.
duration: 28.5            # s: the reference ends at 23.0 s, then 5 s of idle
controller: nlls
spawn: ground             # landed at home, cable slack (sitl.spawn)
vehicle: {tether: cable}
load: hanging
swing_after: 5.0
reference:
  type: cycle
  height: 2.0             # m above home (ENU z) of the hover
  hold: 2.0               # s on the ground before the climb
  arm_at: 2.0             # s: disarmed on the ground until then (motors off, servos holding), armed as the climb starts
  climb_rate: 0.5         # m/s
  hover: 10.0             # s at the height
  descent_rate: 0.3       # m/s
  land_depth: 0.05        # m: the descent ends this far below the landed height, pressing the gear down
  ramp_time: 0.5          # s, each speed ramp
  disarm_at_end: true     # motors off when the descent ends; idle until the duration
