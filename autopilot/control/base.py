"""The template every controller follows: a function of (estimate, reference, parameters).

A controller object holds only its explicit memory (integrators, last output);
``step`` maps the state estimate x = [q, q_dot] (2.63) and a reference to the
actuator command u = [f_R, f_L, tau_aR, tau_aL] (2.60), already saturated.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class Controller(Protocol):
    """What the scenario runner and the autopilot loop call at the control rate."""

    @property
    def mode(self) -> str: ...

    def step(self, x: np.ndarray, ref, dt: float, mode: str | None = None) -> np.ndarray:
        """One control period: estimate ``x``, reference ``ref`` (position, velocity,
        acceleration, yaw and its rates), period ``dt`` -> saturated input."""
        ...
