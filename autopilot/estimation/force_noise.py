"""Emulated noise on the LKFUI's known force T^I (thesis section 5.5: 3-sigma 1 N per axis).

The thesis corrupts the translational forces that the LKFUI treats as known
(computed from the commanded thrusts, 2.55) with white Gaussian noise; this is
that noise, on the autopilot's side of the link, seeded from the run seed on
its own stream (``spawn_key`` "FRC1", independent of the SITL's GPS streams).
"""

from __future__ import annotations

import math

import numpy as np

from runtime.seeding import seeded_stream

_STREAM_FORCE = 0x46524331      # "FRC1"


class ForceNoise:
    """White Gaussian noise on the known translational forces (thesis section 5.5).

    Parameters
    ----------
    sigma3_n : float
        3-sigma per axis, N (thesis: 1 N). Must be >= 0.
    seed : int, numpy.random.SeedSequence or None
        Run seed; the force noise uses its own stream of it, independent of
        the GPS streams of the same seed.
    """

    def __init__(self, sigma3_n: float = 1.0, seed: int | np.random.SeedSequence | None = 0):
        if not math.isfinite(sigma3_n) or sigma3_n < 0:
            raise ValueError(f"ForceNoise: sigma3_n must be finite and >= 0, got {sigma3_n}")
        self.sigma_n = sigma3_n / 3.0
        self._rng = seeded_stream(seed, _STREAM_FORCE)

    def sample(self, size: int | None = None) -> np.ndarray:
        """Noise vector(s): shape (3,) or (size, 3), N."""
        shape = (3,) if size is None else (size, 3)
        return self._rng.standard_normal(shape) * self.sigma_n

    def apply(self, force) -> np.ndarray:
        """``force + noise`` for a force of shape (3,) or (n, 3), N."""
        f = np.asarray(force, dtype=float)
        if f.shape[-1] != 3 or f.ndim > 2:
            raise ValueError(f"ForceNoise.apply: expected shape (3,) or (n, 3), got {f.shape}")
        return f + self.sample(None if f.ndim == 1 else f.shape[0])
