"""A row of the offline runner's in-memory log (:class:`sim.runner.LogRecorder`) in one compiled call.

The row: t, x (20), u (4), reference position (3) and yaw, disturbance (3), estimate position (3) and the
tether columns (6); an empty estimate or tether leaves its columns as they are (NaN).
"""

from __future__ import annotations

from dynamics.jit import kernel

COLUMNS = 41
X_AT, U_AT, REF_AT, PSI_AT, DIST_AT, EST_AT, TETHER_AT = 1, 21, 25, 28, 29, 32, 35


@kernel
def fill_row(block, i, t, x, u, ref_pos, ref_psi, d, est_pos, tether):
    """Row ``i`` of ``block`` (rows x :data:`COLUMNS`), the values copied as numpy's slice assignments copy them
    (ValueError where a value's length does not fit its columns)."""
    row = block[i]
    row[0] = t
    row[X_AT:U_AT] = x
    row[U_AT:REF_AT] = u
    row[REF_AT:PSI_AT] = ref_pos
    row[PSI_AT] = ref_psi
    row[DIST_AT:EST_AT] = d
    if est_pos.shape[0]:
        row[EST_AT:TETHER_AT] = est_pos
    if tether.shape[0]:
        row[TETHER_AT:COLUMNS] = tether
