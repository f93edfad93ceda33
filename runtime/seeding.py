"""Independent random streams derived from one run seed (shared by the SITL's sensors and the autopilot's noise)."""

from __future__ import annotations

import numpy as np


def seeded_stream(seed, stream: int) -> np.random.Generator:
    """Generator for one named stream of a run seed (int, SeedSequence or None).

    Each stream is ``SeedSequence(seed, spawn_key=(stream,))`` (a SeedSequence seed
    keeps its own spawn key in front), so one seed drives every noise source and
    turning one source on or off never shifts another's draws.
    """
    if isinstance(seed, np.random.SeedSequence):
        ss = np.random.SeedSequence(seed.entropy, spawn_key=tuple(seed.spawn_key) + (stream,))
    else:
        ss = np.random.SeedSequence(seed, spawn_key=(stream,))
    return np.random.default_rng(ss)
