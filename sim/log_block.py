"""The columns of the offline runner's in-memory log (:class:`sim.runner.LogRecorder`).

The row: t, x (20), u (4), reference position (3) and yaw, disturbance (3), estimate position (3) and the
tether columns (6); a row without an estimate or a tether leaves those columns NaN.
"""

from __future__ import annotations

COLUMNS = 41
X_AT, U_AT, REF_AT, PSI_AT, DIST_AT, EST_AT, TETHER_AT = 1, 21, 25, 28, 29, 32, 35
