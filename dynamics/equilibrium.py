"""Hover equilibrium: solve B(q) u = G(q) (3.36) for a given yaw."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import TiltrotorModel
from .solution_cache import cached_arrays, exact_key


@dataclass(frozen=True)
class Equilibrium:
    """An equilibrium point x_R = [q_R, 0], u_R of (3.37); ``residual`` is max |B u - G|."""

    q: np.ndarray
    u: np.ndarray
    residual: float

    @property
    def x(self) -> np.ndarray:
        return np.concatenate([self.q, np.zeros(10)])


def hover_equilibrium(model: TiltrotorModel, psi: float = 0.0,
                      position: tuple[float, float, float] = (0.0, 0.0, 0.0),
                      inverted: bool = False) -> Equilibrium:
    """Hover equilibrium of (3.36) at yaw ``psi`` (rad) and the given position.

    ``inverted=True`` balances the load upright above the vehicle (gamma_1 near pi,
    the inverted pendulum of section 4.3.4) instead of hanging below it.

    x, y, z and psi are free (section 3.3.1); the ten unknowns
    [phi, theta, alpha_R, alpha_L, gamma_1, gamma_2, f_R, f_L, tau_aR, tau_aL]
    solve the ten equations B(q) u - G(q) = 0 with f_R, f_L > 0. Solved by
    Levenberg-Marquardt from the level-hover guess, to machine precision, once per model class, parameters
    and arguments (a flight asks four times, a study thousands), in memory and on disk
    (:mod:`dynamics.solution_cache`: a new process reads the same bits instead of importing the solver);
    each call gets its own copy of the arrays.
    """
    psi = float(psi)
    position = tuple(float(c) for c in position)
    key = (type(model), model.params, psi, position, bool(inverted))
    eq = _SOLVED.get(key)
    if eq is None:
        eq = _solved_on_disk(model, psi, position, bool(inverted))
        if len(_SOLVED) >= 256:
            _SOLVED.clear()
        _SOLVED[key] = eq
    return Equilibrium(q=eq.q.copy(), u=eq.u.copy(), residual=eq.residual)


def _solved_on_disk(model: TiltrotorModel, psi: float, position: tuple[float, ...], inverted: bool) -> Equilibrium:
    """:func:`_solve_hover` through the solution cache: q (10), u (4) and the residual in one array."""
    cls = type(model)
    key = (f"{cls.__module__}.{cls.__qualname__} {exact_key(model.params)} psi={psi.hex()} "
           f"position={[c.hex() for c in position]} inverted={inverted}")

    def solve() -> np.ndarray:
        eq = _solve_hover(model, psi, position, inverted)
        return np.concatenate([eq.q, eq.u, [eq.residual]])

    def still_solves(z: np.ndarray) -> bool:      # this model's equations, evaluated as when it was solved
        return z.shape == (15,) and _max_residual(model, z[:10], z[10:14]) == z[14]

    z = cached_arrays("hover", key, ("dynamics/*.py",), solve, valid=still_solves)
    return Equilibrium(q=z[:10].copy(), u=z[10:14].copy(), residual=float(z[14]))


def _max_residual(model: TiltrotorModel, q: np.ndarray, u: np.ndarray) -> float:
    """max |B(q) u - G(q)| of (3.36)."""
    return float(np.max(np.abs(model.generalized_input(q, u) - model.gravity(q))))


_SOLVED: dict[tuple, Equilibrium] = {}


def _solve_hover(model: TiltrotorModel, psi: float, position, inverted: bool) -> Equilibrium:
    """:func:`hover_equilibrium`, solved."""
    from scipy.optimize import least_squares      # here: a cached solution needs no solver (0.5 s to import)

    def unpack(z):
        q = np.array([*position, z[0], z[1], psi, z[2], z[3], z[4], z[5]], dtype=float)
        return q, z[6:10]

    def residual(z):
        q, u = unpack(z)
        return model.generalized_input(q, u) - model.gravity(q)

    half = 0.5 * model.params.mass * model.params.g
    z0 = np.array([0.0, 0.0, 0.0, 0.0, np.pi if inverted else 0.0, 0.0, half, half, 0.0, 0.0])
    sol = least_squares(residual, z0, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000)
    q, u = unpack(sol.x)
    res = _max_residual(model, q, u)
    if u[0] <= 0 or u[1] <= 0 or res > 1e-8:
        raise RuntimeError(f"hover equilibrium not found (residual {res:.3g}, thrusts {u[:2]})")
    return Equilibrium(q=q, u=np.asarray(u, float), residual=res)
