"""Height and climb rate from the barometer while the DGPS is lost.

Between fixes the LKFUI (chapter 5) predicts with the known force and the last
unknown-input estimate; without fixes its height drifts with the model error,
and at touchdown the ground's reaction, a force it does not know, drives it
through the ground. While the DGPS is lost the autopilot takes z and its rate
from this filter instead: a Kalman filter of the vertical channel alone,
state (z, z_dot, a) with the same known force as the LKFUI (2.55) and an
unknown acceleration ``a`` modelled as a random walk (the ground's reaction,
the load being set down), corrected by the barometer's height every control
period. It starts from the estimate and the LKFUI's vertical disturbance at
the moment the fixes stop, and removes the barometer's offset from that
height, so the height carries on from the last DGPS-corrected value.
"""

from __future__ import annotations

import math

import numpy as np

#: 1-sigma growth of the unknown vertical acceleration, m/s^2 per sqrt(s): the ground's reaction
#: (about g at touchdown) is followed within about a second.
ACCEL_WALK = 0.5


class BaroHeight:
    """Vertical Kalman filter on barometric heights (module docstring).

    Parameters
    ----------
    height, climb : float
        The estimate when the DGPS was lost (m above home, m/s).
    accel : float
        The LKFUI's vertical unknown input then, as an acceleration (m/s^2).
    first_reading : float
        The barometer's height then (m); the difference is its offset, removed from every reading.
    noise_sigma : float
        1-sigma noise of a reading (m).
    """

    def __init__(self, height: float, climb: float, accel: float, first_reading: float, noise_sigma: float):
        self.x = np.array([float(height), float(climb), float(accel)])
        self.P = np.diag([noise_sigma ** 2, 0.05 ** 2, 1.0])
        self.offset = float(height) - float(first_reading)
        self.R = max(float(noise_sigma), 1e-3) ** 2

    def update(self, dt: float, known_accel: float, reading: float) -> tuple[float, float]:
        """Predict over ``dt`` with the known vertical acceleration (thrust / m - g), correct with ``reading``.

        A NaN reading predicts only. Returns (height, climb).
        """
        F = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
        b = np.array([0.5 * dt * dt, dt, 0.0])
        self.x = F @ self.x + b * float(known_accel)
        self.P = F @ self.P @ F.T
        self.P[2, 2] += ACCEL_WALK ** 2 * dt
        if math.isfinite(reading):
            s = self.P[0, 0] + self.R
            k = self.P[:, 0] / s
            self.x = self.x + k * (reading + self.offset - self.x[0])
            self.P = self.P - np.outer(k, self.P[0, :])
            self.P = 0.5 * (self.P + self.P.T)
        return float(self.x[0]), float(self.x[1])
