"""The bounds beyond which an offline flight has diverged, and their check on the usual period in one compiled call.

:func:`sim.runner.divergence` names which bound a flight crossed; :func:`inside_bounds` is its fast path, True
only where every bound holds on finite values (anything else goes to the named checks).
"""

from __future__ import annotations

import math

from dynamics.jit import kernel

POSITION_BOUND = 50.0     # m from the reference: beyond it the run has diverged
TILT_BOUND = 1.5          # rad |phi| or |theta|: the vehicle has flipped
RATE_BOUND = 1e3          # rad/s or m/s on any velocity


@kernel
def inside_bounds(x, ref_pos):
    """Every entry of the state ``x`` finite and inside (-RATE_BOUND, RATE_BOUND), phi and theta (x[3], x[4]) in
    [-TILT_BOUND, TILT_BOUND], and the position x[:3] within POSITION_BOUND of a finite ``ref_pos`` on each axis."""
    for i in range(x.shape[0]):
        v = x[i]
        if not (math.isfinite(v) and -RATE_BOUND < v < RATE_BOUND):
            return False
    for i in range(3):
        r = ref_pos[i]
        if not (math.isfinite(r) and abs(x[i] - r) <= POSITION_BOUND):
            return False
    return -TILT_BOUND <= x[3] <= TILT_BOUND and -TILT_BOUND <= x[4] <= TILT_BOUND
