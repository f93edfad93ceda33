"""Plug-in laws for tests/test_campaign.py that kill their own worker process (a real worker death).

``Fragile`` holds the hover trim u_R of (3.36)-(3.37) open loop. Built on a model whose
load is heavier than ``DEADLY_M4`` it SIGKILLs its process at the first step, on every
attempt; otherwise it does so once per token file named by ``TILTROTOR_TEST_KILL_TOKEN``
(claimed by an atomic rename, so exactly one flight's first attempt dies).
"""

from __future__ import annotations

import os
import signal

from dynamics.equilibrium import hover_equilibrium

DEADLY_M4 = 0.3     # kg


def _claim(token: str | None) -> bool:
    if not token:
        return False
    try:
        os.rename(token, token + ".claimed")
    except OSError:
        return False
    return True


class Fragile:
    """Hover trim, open loop; dies with its process when the load is deadly or a kill token is there."""

    name = "fragile"

    def __init__(self, model):
        self.u = hover_equilibrium(model).u.copy()
        self.deadly = model.params.m4 > DEADLY_M4

    def reset(self, estimate, reference, u_applied) -> None:
        pass

    def step(self, estimate, reference, model, dt):
        if self.deadly or _claim(os.environ.get("TILTROTOR_TEST_KILL_TOKEN")):
            os.kill(os.getpid(), signal.SIGKILL)
        return self.u.copy()
