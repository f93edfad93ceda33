"""LMI state-feedback design of chapter 3: D-stable (3.19)-(3.21) and D-stable H-infinity (3.31).

The plant is the 24-state integral-extended linearisation at hover, (3.32) and (3.38):

    dx/dt = A dx + B_u du + B_w d,      z = C_z dx + D_uz du + D_wz d,

and the control law is du = K dx (3.5), so the closed loop is A_f = A + B_u K.

Numerics
--------
The model is badly conditioned (section 3.3.2): the servo-torque input gains
reach 1.4e4 (tiny rotor inertia) while the translational ones are of order 1,
and every D-stable certificate Q has a condition number near 1e8. Solved as
printed, the LMIs make Clarabel fail or return wrong answers. The procedure
used here (:func:`synthesize`) is

1. diagonal balancing of the state and input scaling (:func:`balance`);
2. a max-margin problem -- every LMI <= -t I, t I <= Q <= I, maximise t --
   for a first certificate Q_1 (:func:`max_margin`);
3. a change of coordinates by the Cholesky factor of Q_1, x = L x~ with
   Q_1 = L L^T, so that the certificate becomes Q~ = I (:func:`recentre`);
4. re-solving in these coordinates (the plain feasibility problem with a
   fixed margin 1e-3 against Q~ = I for the D-stable gain, :func:`feasible`;
   min gamma~ for the H-infinity gain), recentring again while the solver
   does not report ``optimal`` or the gain does not verify.

The LMIs are invariant under these similarity transformations (Q~ = T^-1 Q T^-T,
Y~ = R^-1 Y T^-T), and so is the transfer function d -> z, so nothing about the
design changes except the conditioning. The gain is mapped back,
K = R K~ T^-1, and checked independently of the solver: the eigenvalues of
A + B_u K must lie in the region (:func:`in_region`) and, for H-infinity, the
closed-loop norm is computed by :func:`hinf_norm`.

H-infinity bound
----------------
In the form (3.31), with -gamma~ I in both diagonal blocks, the LMI is the
bounded-real lemma scaled by gamma~, so it certifies ||H||_inf < gamma~ itself
(not sqrt(gamma~) as the thesis writes; checked against a frequency sweep).
With the certificate Q shared with the D-region LMIs the bound is conservative,
so :class:`Design` carries both gamma~ and the verified closed-loop norm.

Sampled loop
------------
:func:`design_dstable_discrete` and :func:`design_hinf_discrete` design for the loop the
autopilot flies: the ZOH model with the integral states as accumulators (:func:`discretize`),
the region carried to the z-plane (:class:`ZRegion`), the discrete bounded-real lemma
(:func:`dhinf_lmi`), all written on F = (A - I)/T (:func:`synthesize_discrete`). They are
verified on the sampled loop: the z eigenvalues in the z-region and ||H||_inf by symplectic
bisection (:func:`dhinf_norm`) and a sweep up to Nyquist (:func:`dhinf_sweep`). The region
alone leaves the D-stable gain free; with an :class:`H2Cost` (:func:`thesis_h2_cost`, the
default of ``tiltrotor design dstable --discrete``) it is the in-region gain of least sampled-loop
H2 cost (:func:`_h2_stage`, verified by :func:`dh2_norm`), not the max-margin one. With a
:class:`NoiseBound` the gain is then moved, under fixed certificates, to one whose response to
the estimation error stays within the bound (:func:`_noise_gain_stage` for D-stable,
:func:`_alternating_hinf_stage` for H-infinity).
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dynamics.kinematics import wrap_angle

__all__ = [
    "Region", "THESIS_REGION", "HinfWeights", "thesis_weights", "Design", "LMIError",
    "dregion_lmis", "hinf_lmi", "balance", "max_margin", "feasible", "recentre", "synthesize",
    "design_dstable", "design_hinf", "in_region", "region_margins", "hinf_norm",
    "sigma_max_sweep", "closed_loop", "linear_feedforward", "linear_control",
    "DiscreteModel", "discretize", "ZRegion", "inner_cone", "z_to_s", "zregion_lmis", "dhinf_lmi", "NoiseBound",
    "synthesize_discrete", "design_dstable_discrete", "design_hinf_discrete", "dhinf_norm", "dhinf_sweep",
    "dsigma_max_sweep", "H2Cost", "thesis_h2_cost", "dh2_norm", "dh2_lmis", "FORCES", "ALL_DISTURBANCES",
]


class LMIError(RuntimeError):
    """The LMI solver failed, or returned an answer that does not verify."""


# ---------------------------------------------------------------------------- regions
@dataclass(frozen=True)
class Region:
    """LMI region D of (3.12): half-plane, cone and disk intersected (section 3.2.4).

    Parameters
    ----------
    alpha : float
        Re(s) < -alpha (region 1, LMI (3.16)/(3.19)). The thesis uses 2.4 (it writes sigma = -2.4).
    cone : float
        Half-angle phi in rad of the cone |Im(s)| < tan(phi) |Re(s)| (region 3, (3.18)/(3.21)).
        The thesis uses pi/10.
    radius : float
        Disk |s - center| < radius (region 2, (3.17)/(3.20)). The thesis uses r = 80, c = 0.
    center : float
        Disk centre c on the real axis.
    """

    alpha: float = 2.4
    cone: float = math.pi / 10
    radius: float = 80.0
    center: float = 0.0

    def __post_init__(self):
        if not (0 < self.cone < math.pi / 2):
            raise ValueError(f"cone half-angle must be in (0, pi/2) rad, got {self.cone}")
        if self.radius <= 0:
            raise ValueError(f"disk radius must be positive, got {self.radius}")
        if -self.alpha <= self.center - self.radius:
            raise ValueError("region is empty: the half-plane Re(s) < -alpha misses the disk")

    def tightened(self, fraction: float) -> "Region":
        """The same region shrunk by a relative ``fraction`` (used to make the LMIs strict)."""
        return Region(alpha=self.alpha * (1 + fraction) + fraction, cone=self.cone * (1 - fraction),
                      radius=self.radius * (1 - fraction), center=self.center)

    def as_dict(self) -> dict[str, float]:
        return {"alpha": float(self.alpha), "cone_rad": float(self.cone),
                "cone_deg": float(math.degrees(self.cone)), "radius": float(self.radius),
                "center": float(self.center)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "Region":
        cone = d["cone_rad"] if "cone_rad" in d else math.radians(float(d["cone_deg"]))
        return cls(alpha=float(d["alpha"]), cone=float(cone), radius=float(d["radius"]),
                   center=float(d.get("center", 0.0)))

    @classmethod
    def parse(cls, text: str) -> "Region":
        """``"alpha,cone_deg,radius"`` (command-line form), e.g. ``"1,40,80"``."""
        parts = [p.strip() for p in str(text).split(",")]
        if len(parts) != 3:
            raise ValueError(f"region must be alpha,cone_deg,radius, got {text!r}")
        a, c, r = (float(p) for p in parts)
        return cls(alpha=a, cone=math.radians(c), radius=r)


THESIS_REGION = Region()


def _scipy_linalg():
    """``scipy.linalg``, imported at first use: a flight that designs no gains does without its 0.2 s import."""
    import scipy.linalg

    return scipy.linalg


def region_margins(poles: np.ndarray, region: Region) -> np.ndarray:
    """Signed distances of each pole inside the three region boundaries (positive = inside).

    Columns: [-alpha - Re(s), sin(phi)|Re(s)|... cone margin, radius - |s - c|]; the cone
    margin is -Re(s) sin(phi) - |Im(s)| cos(phi), the distance to the cone's edge.
    """
    s = np.atleast_1d(np.asarray(poles, complex))
    half = -region.alpha - s.real
    cone = -s.real * math.sin(region.cone) - np.abs(s.imag) * math.cos(region.cone)
    disk = region.radius - np.abs(s - region.center)
    return np.column_stack([half, cone, disk])


def in_region(poles: np.ndarray, region: Region, tol: float = 0.0) -> bool:
    """True when every pole satisfies all three constraints of ``region`` strictly.

    Parameters
    ----------
    poles : array_like of complex
        Closed-loop eigenvalues, e.g. ``np.linalg.eigvals(A + B @ K)``.
    region : Region
    tol : float
        Required margin (>= 0) inside every boundary.
    """
    m = region_margins(poles, region)
    return bool(m.size and np.all(m > tol))


# ---------------------------------------------------------------------------- weights
@dataclass(frozen=True)
class HinfWeights:
    """Performance output z = C_z x + D_uz u + D_wz d of (3.22); B_w is the plant's B_d."""

    Cz: np.ndarray
    Duz: np.ndarray
    Dwz: np.ndarray
    name: str = "custom"

    def as_dict(self) -> dict[str, Any]:
        return {"name": self.name, "Cz_diag": np.diag(self.Cz).tolist() if _is_diag(self.Cz) else self.Cz.tolist(),
                "Duz": self.Duz.tolist(), "Dwz": self.Dwz.tolist()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "HinfWeights":
        Cz = np.diag(d["Cz_diag"]) if "Cz_diag" in d else np.asarray(d["Cz"], float)
        return cls(np.asarray(Cz, float), np.asarray(d["Duz"], float), np.asarray(d["Dwz"], float),
                   str(d.get("name", "custom")))


def _is_diag(M: np.ndarray) -> bool:
    return M.shape[0] == M.shape[1] and np.count_nonzero(M - np.diag(np.diag(M))) == 0


def thesis_weights() -> HinfWeights:
    """The weights (3.39)-(3.40) for x = [q, q_dot, int dx, int dy, int dz, int dpsi] and d in R^10.

    Notes
    -----
    D_wz (24 x 10) is as printed: the disturbance on x, y, z enters the rows of the
    translational velocities and of their integrals, the one on phi, theta, psi the
    rows of the angular velocities (and the psi disturbance, via b = [0 0 1], the
    integral of psi), the one on gamma_1, gamma_2 the rows of the load rates.
    D_uz as printed has only 20 rows (10 + 3 + 2 + 1 + 2 + 2) for a 24-row z; it is
    taken as the rows of [q, q_dot] and padded with zero rows for the four integrals.
    """
    cz = [3, 4, 5, 2, 2, 3, 0.2, 0.2, 3, 3, 2, 2, 3, 1 / 3, 1 / 3, 3.5, 1 / 30, 1 / 30, 0.8, 0.8,
          10.5, 10.5, 10, 10]
    Dwz = np.zeros((24, 10))
    Dwz[10:13, 0:3] = np.eye(3)
    Dwz[13:16, 3:6] = np.eye(3)
    Dwz[18:20, 8:10] = np.eye(2)
    Dwz[20:23, 0:3] = np.eye(3)
    Dwz[23, 3:6] = [0.0, 0.0, 1.0]
    Duz = np.zeros((24, 4))
    Duz[10:13, 0:2] = 0.5
    Duz[13:15, 2:4] = 1.0
    Duz[15, 2:4] = 5.0
    Duz[16:18, 2:4] = 5.0 * np.eye(2)
    Duz[18:20, 2:4] = 4.0
    return HinfWeights(np.diag(np.array(cz, float)), Duz, Dwz, "thesis (3.39)-(3.40)")


# ---------------------------------------------------------------------------- LMIs
def _sym(X):
    return (X + X.T) / 2


def dregion_lmis(A: np.ndarray, B: np.ndarray, Q, Y, region: Region) -> list:
    """Left-hand sides of the D-region LMIs (3.19)-(3.21) for A_f = A + B K, Y = K Q.

    Each returned (symmetric cvxpy) expression must be negative definite.

    Parameters
    ----------
    A, B : ndarray
        Plant matrices (n x n, n x m).
    Q : cvxpy Variable (n x n, symmetric)
    Y : cvxpy Variable (m x n)
    region : Region

    Returns
    -------
    list
        [(3.19) n x n, (3.20) 2n x 2n, (3.21) 2n x 2n].
    """
    import cvxpy as cp

    X = A @ Q + B @ Y                    # A_f Q
    He = X + X.T
    Sk = X - X.T
    a, r, c = region.alpha, region.radius, region.center
    sp, cpp = math.sin(region.cone), math.cos(region.cone)
    half = 2 * a * Q + He                                            # (3.19)
    disk = cp.bmat([[-r * Q, -c * Q + X], [-c * Q + X.T, -r * Q]])   # (3.20)
    cone = cp.bmat([[sp * He, cpp * Sk], [-cpp * Sk, sp * He]])      # (3.21)
    return [_sym(half), _sym(disk), _sym(cone)]


def hinf_lmi(A, Bu, Bw, Cz, Duz, Dwz, Q, Y, gamma):
    """Left-hand side of (3.31); negative definite implies ||H||_inf < gamma~ (see module notes)."""
    import cvxpy as cp

    nw, nz = Bw.shape[1], Cz.shape[0]
    X = A @ Q + Bu @ Y
    CQ = Cz @ Q + Duz @ Y
    M = cp.bmat([[X + X.T, Bw, CQ.T],
                 [Bw.T, -gamma * np.eye(nw), Dwz.T],
                 [CQ, Dwz, -gamma * np.eye(nz)]])
    return _sym(M)


# ---------------------------------------------------------------------------- scaling
def balance(A: np.ndarray, B: np.ndarray, K: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal state and input scalings (S, R) that balance the pair (A, B).

    Input columns of B are first normalised; then the interconnection
    [[A, B R], [K0, 0]] (K0 = (B R)^T if no gain is given) is balanced by
    powers of two (LAPACK gebal), giving x = S x_bar, u = R u_bar with
    A_bar = S^-1 A S and B_bar = S^-1 B R of comparable entries.

    Returns
    -------
    S, R : ndarray
        Positive diagonal scalings (vectors) of the states and inputs.
    """
    n, m = B.shape
    colmax = np.abs(B).max(axis=0)
    R = 1.0 / np.where(colmax > 0, colmax, 1.0)
    Bn = B * R
    K0 = Bn.T if K is None else K / R[:, None]
    Mb = np.block([[A, Bn], [K0, np.zeros((m, m))]])
    _, (d, _) = _scipy_linalg().matrix_balance(Mb, permute=False, separate=True)
    S = d[:n] / d[n:].mean()
    R = R * d[n:] / d[n:].mean()
    return S, R


# ---------------------------------------------------------------------------- solving
def _solver_error(exc: Exception) -> str:
    """The status a stage reports for a solver that raised: ``solver_error: <type>: <first line>``."""
    return f"solver_error: {type(exc).__name__}: {exc}".splitlines()[0]


def _solve(prob, solver: str = "CLARABEL", **opts) -> str:
    try:
        prob.solve(solver=solver, **opts)
    except Exception as exc:  # cvxpy.error.SolverError and numerical failures
        return _solver_error(exc)
    return str(prob.status)


def max_margin(A: np.ndarray, B: np.ndarray, region: Region, extra=None,
               solver: str = "CLARABEL") -> dict[str, Any]:
    """Max-margin D-stable problem: every LMI of (3.19)-(3.21) <= -t I, t I <= Q <= I, max t.

    Parameters
    ----------
    A, B : ndarray
        Plant, preferably balanced (:func:`balance`) or recentred (:func:`recentre`).
    region : Region
    extra : callable, optional
        ``extra(Q, Y) -> list of constraints`` added to the problem.

    Returns
    -------
    dict
        ``status``, ``Q``, ``Y``, ``t`` (None when the solver failed) and ``solve_s``.
    """
    import cvxpy as cp

    n, m = B.shape
    Q = cp.Variable((n, n), symmetric=True)
    Y = cp.Variable((m, n))
    t = cp.Variable()
    cons = [L << -t * np.eye(L.shape[0]) for L in dregion_lmis(A, B, Q, Y, region)]
    cons += [Q >> t * np.eye(n), Q << np.eye(n)]
    if extra is not None:
        cons += list(extra(Q, Y))
    prob = cp.Problem(cp.Maximize(t), cons)
    t0 = time.perf_counter()
    status = _solve(prob, solver)
    out = {"status": status, "solve_s": time.perf_counter() - t0, "Q": None, "Y": None, "t": None}
    if Q.value is not None and status in ("optimal", "optimal_inaccurate"):
        out.update(Q=_symv(Q.value), Y=np.asarray(Y.value), t=float(t.value))
    return out


def feasible(A: np.ndarray, B: np.ndarray, region: Region, margin: float = 1e-3,
             solver: str = "CLARABEL") -> dict[str, Any]:
    """Plain D-stability feasibility (3.19)-(3.21) with a fixed margin: LMIs <= -margin I, margin I <= Q <= I.

    Meant for recentred coordinates (:func:`recentre`), where the previous certificate
    is Q = I and a margin of 1e-3 is small against it; Clarabel then converges in a few
    iterations to ``optimal``.
    """
    import cvxpy as cp

    n, m = B.shape
    Q = cp.Variable((n, n), symmetric=True)
    Y = cp.Variable((m, n))
    cons = [L << -margin * np.eye(L.shape[0]) for L in dregion_lmis(A, B, Q, Y, region)]
    cons += [Q >> margin * np.eye(n), Q << np.eye(n)]
    prob = cp.Problem(cp.Minimize(0), cons)
    t0 = time.perf_counter()
    status = _solve(prob, solver)
    out = {"status": status, "solve_s": time.perf_counter() - t0, "Q": None, "Y": None}
    if Q.value is not None and status in ("optimal", "optimal_inaccurate"):
        out.update(Q=_symv(Q.value), Y=np.asarray(Y.value))
    return out


def _symv(M: np.ndarray) -> np.ndarray:
    return (np.asarray(M) + np.asarray(M).T) / 2


def recentre(Q: np.ndarray) -> np.ndarray:
    """Cholesky factor L of a certificate, Q = L L^T; in x = L x~ the certificate is I.

    Eigenvalues of Q below 1e-14 max(eig) are lifted first so the factor exists.
    """
    Q = _symv(Q)
    w, V = np.linalg.eigh(Q)
    floor = 1e-14 * max(w.max(), 1e-300)
    if w.min() <= floor:
        Q = (V * np.maximum(w, floor)) @ V.T
    return np.linalg.cholesky(_symv(Q))


def _hinf_problem(A, Bu, Bw, Cz, Duz, Dwz, region: Region, eps: float, margin: float, solver: str):
    import cvxpy as cp

    n, m = Bu.shape
    Q = cp.Variable((n, n), symmetric=True)
    Y = cp.Variable((m, n))
    g = cp.Variable()
    cons = [L << -margin * np.eye(L.shape[0]) for L in dregion_lmis(A, Bu, Q, Y, region)]
    cons += [hinf_lmi(A, Bu, Bw, Cz, Duz, Dwz, Q, Y, g) << -eps * np.eye(n + Bw.shape[1] + Cz.shape[0]),
             Q >> margin * np.eye(n)]
    prob = cp.Problem(cp.Minimize(g), cons)
    t0 = time.perf_counter()
    status = _solve(prob, solver)
    out = {"status": status, "solve_s": time.perf_counter() - t0, "Q": None, "Y": None, "gamma": None}
    if Q.value is not None and status in ("optimal", "optimal_inaccurate"):
        out.update(Q=_symv(Q.value), Y=np.asarray(Y.value), gamma=float(g.value))
    return out


@dataclass
class Design:
    """A designed state-feedback gain du = K dx and its verification.

    Attributes
    ----------
    K : ndarray (m x n)
        Gain on the 24-state error [dq, dq_dot, int dx, int dy, int dz, int dpsi].
    poles : ndarray of complex
        Eigenvalues of A + B_u K, recomputed from the plant (not from the solver).
    in_region : bool
        Every pole strictly inside ``region``.
    gamma_tilde : float or None
        The H-infinity bound of (3.31) found by the solver (None for D-stable).
    hinf : float or None
        ||H||_inf of the closed loop d -> z, verified by :func:`hinf_norm`.
    solve_s : float
        Total solver wall time (all stages).
    status : str
        Solver status of the final stage ("optimal" unless flagged).
    region : Region
    weights : HinfWeights or None
    stages : list of dict
        Status and time of each stage (balance/max-margin/recentre/re-solve).
    """

    K: np.ndarray
    poles: np.ndarray
    in_region: bool
    gamma_tilde: float | None
    hinf: float | None
    solve_s: float
    status: str
    region: Region
    weights: HinfWeights | None = None
    kind: str = "dstable"
    stages: list = field(default_factory=list)
    discrete: bool = False
    rate_hz: float | None = None
    z_region: "ZRegion | None" = None
    hinf_sweep: float | None = None
    noise: "NoiseBound | None" = None
    h2_cost: "H2Cost | None" = None
    h2: float | None = None
    h2_bound: float | None = None

    def summary(self) -> dict[str, Any]:
        """The ``--json`` view: K, poles ([re, im] pairs), in_region, hinf, solve_s and extras.

        For a sampled-loop design (``discrete``) the poles are the eigenvalues z of A + B_u K
        at ``rate_hz``, ``s_poles`` their ln(z)/T, ``hinf`` the symplectic-bisection norm and
        ``hinf_sweep`` the frequency-sweep one.
        """
        d = {"kind": self.kind, "K": np.asarray(self.K).tolist(),
             "poles": [[float(p.real), float(p.imag)] for p in self.poles],
             "in_region": bool(self.in_region), "hinf": None if self.hinf is None else float(self.hinf),
             "gamma_tilde": None if self.gamma_tilde is None else float(self.gamma_tilde),
             "solve_s": float(self.solve_s), "status": self.status, "region": self.region.as_dict(),
             "discrete": bool(self.discrete)}
        if self.discrete:
            s = z_to_s(self.poles, self.rate_hz)
            d.update(rate_hz=float(self.rate_hz), z_region=self.z_region.as_dict(),
                     s_poles=[[float(p.real), float(p.imag)] for p in s],
                     s_in_region=bool(in_region(s, self.region)),
                     hinf_sweep=None if self.hinf_sweep is None else float(self.hinf_sweep),
                     noise=None if self.noise is None else {**self.noise.as_dict(),
                                                            "peaks": self.noise.peaks(self.K).tolist()},
                     h2=self.h2_summary())
        return d

    def h2_summary(self) -> dict[str, Any] | None:
        """The H2 selection of a sampled-loop D-stable design: the cost, its verified and certified norms."""
        if self.h2_cost is None:
            return None
        return {**self.h2_cost.as_dict(), "h2": float(self.h2), "h2_bound": float(self.h2_bound)}


def closed_loop(A, Bu, Bw, Cz, Duz, Dwz, K):
    """Closed-loop (A_f, B_w, C_z + D_uz K, D_wz) of (3.22) under du = K dx."""
    return A + Bu @ K, Bw, Cz + Duz @ K, Dwz


def synthesize(A: np.ndarray, Bu: np.ndarray, region: Region, hinf: tuple | None = None, *,
               tighten: float = 2e-3, max_rounds: int = 4, margin: float = 1e-3, solver: str = "CLARABEL",
               verbose: bool = False) -> dict[str, Any]:
    """Balance, max-margin, recentre and re-solve (module notes); returns K and stage records.

    Parameters
    ----------
    A, Bu : ndarray
        Plant (3.38) with the integral states (3.32).
    region : Region
        Target region; the LMIs use ``region.tightened(tighten)`` so the verified
        poles are strictly inside.
    hinf : (Bw, Cz, Duz, Dwz), optional
        When given, the final stages minimise gamma~ subject to (3.19)-(3.21) and (3.31).
    max_rounds : int
        Re-solves (each recentred on the previous certificate) allowed until the
        solver reports ``optimal`` and the gain verifies.

    Returns
    -------
    dict
        ``K``, ``gamma`` (or None), ``status``, ``solve_s``, ``stages``.

    Raises
    ------
    LMIError
        When no stage yields a certificate.
    """
    n, m = Bu.shape
    reg = region.tightened(tighten)
    stages: list[dict[str, Any]] = []
    S, R = balance(A, Bu)
    T = np.diag(S)                      # x = T x~, u = diag(R) u~
    Rm = np.diag(R)

    def coords(T):
        Ti = np.linalg.inv(T)
        return Ti @ A @ T, Ti @ Bu @ Rm

    def log(name, res, extra=None):
        rec = {"stage": name, "status": res["status"], "solve_s": round(res["solve_s"], 3)}
        if extra:
            rec.update(extra)
        stages.append(rec)
        if verbose:
            print(rec)

    # (1)-(2): balanced coordinates, max-margin certificate
    At, Bt = coords(T)
    res = max_margin(At, Bt, reg, solver=solver)
    log("max-margin (balanced)", res, {"t": res["t"]})
    if res["Q"] is None or res["t"] is None or res["t"] <= 0:
        raise LMIError(f"no D-stable certificate in balanced coordinates (status {res['status']}, "
                       f"margin {res['t']})")
    best_K = Rm @ res["Y"] @ np.linalg.inv(res["Q"]) @ np.linalg.inv(T)
    final = res
    gamma = None
    for k in range(max_rounds):
        # (3) recentre on the current certificate
        T = T @ recentre(final["Q"])
        At, Bt = coords(T)
        # re-balance the inputs in the new coordinates
        if hinf is None:
            res = feasible(At, Bt, reg, margin=margin, solver=solver)
            log(f"feasibility (recentred {k + 1})", res, {"margin": margin})
        else:
            Bw, Cz, Duz, Dwz = hinf
            Ti = np.linalg.inv(T)
            res = _hinf_problem(At, Bt, Ti @ Bw, Cz @ T, Duz @ Rm, Dwz, reg, 1e-6, margin, solver)
            log(f"min gamma (recentred {k + 1})", res, {"gamma": res["gamma"]})
        if res["Q"] is None:
            continue
        K = Rm @ res["Y"] @ np.linalg.inv(res["Q"]) @ np.linalg.inv(T)
        ok = in_region(np.linalg.eigvals(A + Bu @ K), region)
        final = res
        if ok:
            best_K = K
            gamma = res.get("gamma")
        if res["status"] == "optimal" and ok:
            break
    total = sum(s["solve_s"] for s in stages)
    return {"K": best_K, "gamma": gamma, "status": stages[-1]["status"], "solve_s": total,
            "stages": stages}


def _finish(A, Bu, region, out, kind, weights=None, hinf_data=None) -> Design:
    K = out["K"]
    poles = np.linalg.eigvals(A + Bu @ K)
    poles = poles[np.lexsort((poles.imag, poles.real))]
    ok = in_region(poles, region)
    hn = None
    if hinf_data is not None:
        Bw, Cz, Duz, Dwz = hinf_data
        hn = hinf_norm(*closed_loop(A, Bu, Bw, Cz, Duz, Dwz, K))
    if out["status"] != "optimal":
        warnings.warn(f"LMI solver status {out['status']!r} in the final stage; the gain was verified "
                      f"independently (in region: {ok})", RuntimeWarning, stacklevel=3)
    return Design(K=K, poles=poles, in_region=ok, gamma_tilde=out["gamma"], hinf=hn, solve_s=out["solve_s"],
                  status=out["status"], region=region, weights=weights, kind=kind, stages=out["stages"])


def design_dstable(lin24, region: Region = THESIS_REGION, **kw) -> Design:
    """D-stable gain from (3.19)-(3.21) (section 3.3.3).

    Parameters
    ----------
    lin24 : dynamics.linearize.LinearModel
        The 24-state model of (3.32) (``extend_with_integrals(linearize(...))``).
    region : Region
        Default: Re(s) < -2.4, cone pi/10, disk r = 80 at 0 (thesis).
    **kw
        Passed to :func:`synthesize`.

    Returns
    -------
    Design
        With ``in_region`` recomputed from eig(A + B_u K).
    """
    out = synthesize(lin24.A, lin24.B_u, region, None, **kw)
    return _finish(lin24.A, lin24.B_u, region, out, "dstable")


def design_hinf(lin24, region: Region = THESIS_REGION, weights: HinfWeights | None = None, **kw) -> Design:
    """D-stable H-infinity gain: (3.19)-(3.21) with (3.31), minimising gamma~ (section 3.3.4).

    Parameters
    ----------
    lin24 : dynamics.linearize.LinearModel
        The 24-state model; B_w = ``lin24.B_d`` (generalized-force disturbances).
    region : Region
    weights : HinfWeights
        Default :func:`thesis_weights` (3.39)-(3.40).

    Returns
    -------
    Design
        ``gamma_tilde`` is the LMI bound, ``hinf`` the verified ||H||_inf.
    """
    w = weights or thesis_weights()
    data = (lin24.B_d, w.Cz, w.Duz, w.Dwz)
    out = synthesize(lin24.A, lin24.B_u, region, data, **kw)
    return _finish(lin24.A, lin24.B_u, region, out, "hinf", w, data)


# ---------------------------------------------------------------------------- H-infinity norm
def sigma_max_sweep(A, B, C, D, omegas: np.ndarray) -> np.ndarray:
    """Largest singular value of C (j w I - A)^-1 B + D at each frequency (a frequency sweep)."""
    n = A.shape[0]
    out = np.empty(len(omegas))
    for i, w in enumerate(omegas):
        G = C @ np.linalg.solve(1j * w * np.eye(n) - A, B) + D
        out[i] = np.linalg.svd(G, compute_uv=False)[0]
    return out


def hinf_norm(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray | None = None,
              rtol: float = 1e-6, max_iter: int = 200) -> float:
    """||C (sI - A)^-1 B + D||_inf by Hamiltonian bisection (Boyd-Balakrishnan-Bruinsma).

    gamma > ||G||_inf iff the Hamiltonian
    H(gamma) = [[A + B R^-1 D^T C, B R^-1 B^T], [-C^T (I + D R^-1 D^T) C, -(A + B R^-1 D^T C)^T]],
    R = gamma^2 I - D^T D, has no eigenvalue on the imaginary axis. The lower bound is
    raised to the peak of sigma_max at the midpoints of the imaginary eigenvalues
    (quadratic convergence); when no eigenvalue is imaginary the upper bound drops to gamma.
    The state is balanced first (the norm is invariant under similarity).

    Returns
    -------
    float
        The norm (to relative ``rtol``); ``inf`` when A is not Hurwitz.
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    C = np.asarray(C, float)
    D = np.zeros((C.shape[0], B.shape[1])) if D is None else np.asarray(D, float)
    if np.max(np.linalg.eigvals(A).real) >= 0:
        return math.inf
    _, (s, _) = _scipy_linalg().matrix_balance(A, permute=False, separate=True)
    A = A * (1 / s)[:, None] * s[None, :]
    B = B / s[:, None]
    C = C * s[None, :]
    poles = np.linalg.eigvals(A)
    cand = np.concatenate([[0.0], np.abs(poles), np.abs(poles.imag)])
    cand = np.unique(cand[np.isfinite(cand)])
    lb = float(np.max(sigma_max_sweep(A, B, C, D, cand)))
    lb = max(lb, np.linalg.svd(D, compute_uv=False)[0] if D.size else 0.0)
    eye_u, eye_y = np.eye(D.shape[1]), np.eye(D.shape[0])
    for _ in range(max_iter):
        g = lb * (1 + 2 * rtol)
        Rinv = np.linalg.inv(g * g * eye_u - D.T @ D)
        Ah = A + B @ Rinv @ D.T @ C
        H = np.block([[Ah, B @ Rinv @ B.T], [-C.T @ (eye_y + D @ Rinv @ D.T) @ C, -Ah.T]])
        ev = np.linalg.eigvals(H)
        scale = max(1.0, float(np.max(np.abs(ev))))
        w = np.unique(np.abs(ev[np.abs(ev.real) < 1e-9 * scale].imag))
        if w.size == 0:
            return lb                       # lb is attained and g = lb (1 + 2 rtol) is an upper bound
        mids = (w[:-1] + w[1:]) / 2 if w.size > 1 else w
        new = float(np.max(sigma_max_sweep(A, B, C, D, np.concatenate([mids, w]))))
        if new <= lb * (1 + rtol):          # numerically on the axis: no further rise possible
            return lb
        lb = new
    return lb


# ---------------------------------------------------------------------------- control law
def linear_feedforward(model, q_ref: np.ndarray, qd_ref: np.ndarray | None = None,
                       qdd_ref: np.ndarray | None = None, q_R: np.ndarray | None = None) -> np.ndarray:
    """Feed-forward input (3.41): u_R = B^+(q_R) {M(q_R) qdd_ref + [C(q_R, 0) + mu] qd_ref + G(q_R)}.

    Parameters
    ----------
    model : dynamics.model.TiltrotorModel
        Nominal model used for the design.
    q_ref : ndarray (10,)
        Reference configuration; when ``q_R`` is not given it is the linearisation
        point (x_ref, y_ref, z_ref, psi_ref and the hover angles).
    qd_ref, qdd_ref : ndarray (10,), optional
        Reference velocities and accelerations (zero when omitted).
    q_R : ndarray (10,), optional
        The equilibrium configuration whose M, C, G, B are used.

    Notes
    -----
    B^+ = (B^T B)^-1 B^T is the left pseudo-inverse (3.41). The thesis prints [C - mu];
    with friction as the generalized force -mu q_dot (model notes) the force needed
    to sustain qd_ref is (C + mu) qd_ref. At q_R = hover and zero rates this returns
    the hover input u_R of (3.37).
    """
    q = np.asarray(q_ref if q_R is None else q_R, float)
    qd = np.zeros(10) if qd_ref is None else np.asarray(qd_ref, float)
    qdd = np.zeros(10) if qdd_ref is None else np.asarray(qdd_ref, float)
    B = model.input_matrix(q)
    C = model.coriolis_matrix(q, np.zeros(10))
    mu = np.asarray(model.params.mu, float)
    rhs = model.mass_matrix(q) @ qdd + C @ qd + mu * qd + model.gravity(q)
    return np.linalg.solve(B.T @ B, B.T @ rhs)


def linear_control(K: np.ndarray, x24: np.ndarray, x_ref24: np.ndarray, u_R: np.ndarray,
                   params=None) -> np.ndarray:
    """u = K dx + u_R (section 3.4), saturated to the actuator limits when ``params`` is given.

    Parameters
    ----------
    K : ndarray (4 x 24)
    x24 : ndarray (24,)
        [q, q_dot, int x, int y, int z, int psi] of the vehicle (the integrals are the
        controller's integrals of the tracking errors q_i - q_ref_i).
    x_ref24 : ndarray (24,)
        Reference [q_R, qd_ref, 0, 0, 0, 0] (use zeros for the integral slots when
        ``x24`` already holds the error integrals).
    u_R : ndarray (4,)
        Feed-forward of (3.41) (:func:`linear_feedforward`).
    params : VehicleParams, optional
        Actuator limits (``params.saturate``).
    """
    dx = np.asarray(x24, float) - np.asarray(x_ref24, float)
    dx[5] = wrap_angle(float(dx[5]))      # the yaw error, in [-pi, pi)
    u = np.asarray(K, float) @ dx + np.asarray(u_R, float)
    return params.saturate(u) if params is not None else u


# ============================================================================ sampled loop
# Discrete-time synthesis at the autopilot's rate (issue 15). The 24-state model of (3.32)
# is discretised with the zero-order hold, the integral states being the accumulators the
# law flies (autopilot.control.linear: i_{k+1} = i_k + T e_k, u_k = K [x_k; i_k]).
@dataclass(frozen=True)
class DiscreteModel:
    """x_{k+1} = A x_k + B_u u_k + B_d d_k at ``rate_hz`` (ZOH on u and d, accumulators on 20:24).

    ``F = (A - I) / T`` and ``G_u = B_u / T``, ``G_d = B_d / T`` are the rescaled matrices the
    synthesis works with: z = 1 + T f maps every z-plane condition to one on F with margins
    of order 1 instead of order T (module notes of :func:`synthesize_discrete`).
    """

    A: np.ndarray
    B_u: np.ndarray
    B_d: np.ndarray
    rate_hz: float

    @property
    def T(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def F(self) -> np.ndarray:
        return (self.A - np.eye(self.A.shape[0])) * self.rate_hz

    @property
    def G_u(self) -> np.ndarray:
        return self.B_u * self.rate_hz

    @property
    def G_d(self) -> np.ndarray:
        return self.B_d * self.rate_hz


def discretize(lin24, rate_hz: float) -> DiscreteModel:
    """ZOH discretisation of the 24-state model (3.32) with the integrals as discrete accumulators.

    Parameters
    ----------
    lin24 : dynamics.linearize.LinearModel
        ``extend_with_integrals(linearize(...))``; rows 20:24 of its A select the integrated errors.
    rate_hz : float
        Control rate (the hold period is T = 1 / rate_hz).

    Returns
    -------
    DiscreteModel
        A = [[Phi, 0], [T S, I]], B_u = [Gamma_u; 0], B_d = [Gamma_d; 0] with (Phi, Gamma) the
        exact ZOH of the 20-state plant and S the selection of x, y, z, psi: the law's
        ``integ += err * dt`` after the command u_k = K [x_k; integ_k].
    """
    if not rate_hz > 0:
        raise ValueError(f"rate must be positive, got {rate_hz}")
    T = 1.0 / rate_hz
    n0 = 20
    A0, Bu0, Bd0 = lin24.A[:n0, :n0], lin24.B_u[:n0], lin24.B_d[:n0]
    m, nw = Bu0.shape[1], Bd0.shape[1]
    M = np.zeros((n0 + m + nw, n0 + m + nw))
    M[:n0, :n0], M[:n0, n0:n0 + m], M[:n0, n0 + m:] = A0, Bu0, Bd0
    E = _scipy_linalg().expm(M * T)
    k = lin24.A.shape[0] - n0
    A = np.eye(n0 + k)
    A[:n0, :n0] = E[:n0, :n0]
    A[n0:, :n0] = T * lin24.A[n0:, :n0]
    Bu = np.vstack([E[:n0, n0:n0 + m], np.zeros((k, m))])
    Bd = np.vstack([E[:n0, n0 + m:], np.zeros((k, nw))])
    return DiscreteModel(A, Bu, Bd, float(rate_hz))


@dataclass(frozen=True)
class ZRegion:
    """z-plane region of the sampled loop: three LMI regions intersected.

    - D1 ``|z| < r_decay`` = e^(-alpha T): exactly Re(s) < -alpha under z = e^(sT);
    - D2 ``|z - 1| < rho`` = 1 - e^(-r T): the thesis disk |s| < r, matched on the real axis
      (z = e^(-rT) on the boundary); inside the cone it lies within the exact image;
    - D3 a cone with apex z = 1 and half-angle ``cone`` about the negative real axis,
      |Im z| < tan(cone) (1 - Re z). The exact image of the thesis cone (a damping bound) is
      bounded by logarithmic spirals, not an LMI region: ``cone_rule = "matched"`` takes the
      thesis angle (tangent to the spirals at z = 1, so poles far from z = 1 may be slightly
      under-damped in s), ``"inner"`` the largest cone for which D1 & D2 & D3 lies inside the
      exact image of the s-region (:func:`inner_cone`), so that s = ln(z)/T is in the thesis region.

    Every condition is imposed on f = (z - 1)/T (:class:`DiscreteModel`), where D1 is the disk
    |f + 1/T| < r_decay/T, D2 the disk |f| < rho/T and D3 the same cone at f = 0.
    """

    r_decay: float
    rho: float
    cone: float
    rate_hz: float
    s_region: Region | None = None
    cone_rule: str = "custom"

    def __post_init__(self):
        if not (0 < self.r_decay < 1 and 0 < self.rho <= 1 and 0 < self.cone < math.pi / 2):
            raise ValueError(f"bad z-region r_decay={self.r_decay}, rho={self.rho}, cone={self.cone}")

    @classmethod
    def from_s_region(cls, region: Region, rate_hz: float, cone_rule: str = "inner") -> "ZRegion":
        """The z-region corresponding to the thesis's s-region at ``rate_hz`` (class notes)."""
        T = 1.0 / rate_hz
        r1, rho = math.exp(-region.alpha * T), 1.0 - math.exp(-region.radius * T)
        if cone_rule == "matched":
            cone = region.cone
        elif cone_rule == "inner":
            cone = inner_cone(region, rate_hz)
        else:
            raise ValueError(f"cone_rule must be 'inner' or 'matched', got {cone_rule!r}")
        return cls(r1, rho, cone, float(rate_hz), region, cone_rule)

    def tightened(self, fraction: float) -> "ZRegion":
        """Shrunk by ``fraction`` of each margin in f = (z - 1)/T (used to make the LMIs strict)."""
        return ZRegion(1 - (1 - self.r_decay) * (1 + fraction), self.rho * (1 - fraction),
                       self.cone * (1 - fraction), self.rate_hz, self.s_region, self.cone_rule)

    def margins(self, z: np.ndarray) -> np.ndarray:
        """Distances (in z) of each eigenvalue inside D1, D2, D3; positive = inside."""
        z = np.atleast_1d(np.asarray(z, complex))
        return np.column_stack([self.r_decay - np.abs(z), self.rho - np.abs(z - 1),
                                (1 - z.real) * math.sin(self.cone) - np.abs(z.imag) * math.cos(self.cone)])

    def contains(self, z: np.ndarray, tol: float = 0.0) -> bool:
        m = self.margins(z)
        return bool(m.size and np.all(m > tol))

    def as_dict(self) -> dict[str, Any]:
        return {"r_decay": float(self.r_decay), "rho": float(self.rho), "cone_rad": float(self.cone),
                "cone_deg": float(math.degrees(self.cone)), "rate_hz": float(self.rate_hz),
                "cone_rule": self.cone_rule}

    @classmethod
    def from_dict(cls, d: dict[str, Any], s_region: Region | None = None) -> "ZRegion":
        return cls(float(d["r_decay"]), float(d["rho"]), float(d["cone_rad"]), float(d["rate_hz"]), s_region,
                   str(d.get("cone_rule", "custom")))


def _zregion_samples(r1: float, rho: float, cone: float, k: int = 4000) -> np.ndarray:
    """Points on the boundary of D1 & D2 & D3 (upper half; the region is symmetric)."""
    th = np.linspace(0, math.pi, k)
    pts = np.concatenate([r1 * np.exp(1j * th), 1 - rho * np.exp(-1j * th),
                          1 + np.linspace(0, 1, k)[:, None].ravel() * rho * np.exp(1j * (math.pi - cone))])
    inside = ((np.abs(pts) <= r1 + 1e-12) & (np.abs(pts - 1) <= rho + 1e-12)
              & ((1 - pts.real) * math.sin(cone) - np.abs(pts.imag) * math.cos(cone) >= -1e-12))
    return pts[inside]


def inner_cone(region: Region, rate_hz: float) -> float:
    """Largest cone half-angle at z = 1 whose z-region lies inside e^(T x region) (bisection).

    A point z is in the image iff s = ln(z)/T (principal branch, |Im s| < pi/T) satisfies
    the three constraints of ``region``; the region's boundary is checked on a dense sample.
    """
    T = 1.0 / rate_hz
    r1, rho = math.exp(-region.alpha * T), 1.0 - math.exp(-region.radius * T)

    def ok(c):
        z = _zregion_samples(r1, rho, c)
        return bool(np.all(region_margins(np.log(z) / T, region).min(axis=1) > -1e-9 * region.radius))

    lo, hi = 1e-4, region.cone * 1.5
    if not ok(lo):
        raise ValueError("no cone at z = 1 fits inside the image of the region at this rate")
    for _ in range(40):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def z_to_s(z: np.ndarray, rate_hz: float) -> np.ndarray:
    """s = ln(z) / T, the continuous-time equivalent of sampled-loop eigenvalues."""
    return np.log(np.asarray(z, complex)) * rate_hz


# ---------------------------------------------------------------------------- dual SDP
class _DualSDP:
    """Small SDP front end: affine LMIs in named matrix variables, solved through the conic dual.

    The primal is min c^T x s.t. F_j(x) = F_j0 + sum_i x_i F_ji <= 0 (each j). The coefficients
    are read off by evaluating the LMI callable at unit vectors (the LMIs are written once,
    in numpy). Clarabel is fed the dual, max sum_j <F_j0, Z_j> s.t. sum_j <F_ji, Z_j> = -c_i,
    Z_j >= 0, whose equality multipliers are x: the primal has few variables (~400) and
    large PSD slacks, the dual the reverse, and Clarabel's KKT system is far cheaper there.
    """

    def __init__(self):
        self.blocks: list = []
        self.N = 0

    def sym(self, name: str, n: int) -> None:
        self.blocks.append((name, "sym", n, self.N))
        self.N += n * (n + 1) // 2

    def full(self, name: str, r: int, c: int) -> None:
        self.blocks.append((name, "full", (r, c), self.N))
        self.N += r * c

    def scalar(self, name: str) -> None:
        self.blocks.append((name, "scalar", None, self.N))
        self.N += 1

    def unpack(self, x: np.ndarray) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for name, kind, shape, off in self.blocks:
            if kind == "scalar":
                out[name] = float(x[off])
            elif kind == "full":
                r, c = shape
                out[name] = np.asarray(x[off:off + r * c], float).reshape(r, c)
            else:
                iu = np.triu_indices(shape)
                M = np.zeros((shape, shape))
                M[iu] = x[off:off + len(iu[0])]
                out[name] = M + M.T - np.diag(np.diag(M))
        return out

    def solve(self, lmis, objective, solver: str = "CLARABEL", form: str = "dual") -> dict[str, Any]:
        """Solve; returns ``status``, ``solve_s`` and ``values`` (dict, None on failure).

        ``form="dual"`` feeds Clarabel the conic dual (class notes); ``"primal"`` the LMIs
        themselves, with the same coefficients and scaling (slower, but more robust where
        the disturbance and output blocks span many decades, as in the bounded-real lemma).
        ``solver="SDPA"`` hands the same coefficients to :func:`_solve_sdpa` (``form`` does not apply).
        """
        import cvxpy as cp
        import scipy.sparse as sps

        N = self.N
        zero = self.unpack(np.zeros(N))
        F0 = [np.asarray(L, float) for L in lmis(zero)]
        c0 = float(objective(zero))
        c = np.zeros(N)
        trip: list[list] = [[] for _ in F0]
        for i in range(N):
            e = np.zeros(N)
            e[i] = 1.0
            v = self.unpack(e)
            c[i] = float(objective(v)) - c0
            for j, (L, L0) in enumerate(zip(lmis(v), F0)):
                d = (np.asarray(L, float) - L0).ravel()
                nz = np.flatnonzero(np.abs(d) > 1e-15 * max(1.0, float(np.abs(d).max())))
                trip[j].append((np.full(nz.size, i), nz, d[nz]))
        mats = []
        for j, L0 in enumerate(F0):
            s = L0.shape[0]
            r, col, val = (np.concatenate(a) for a in zip(*trip[j]))
            Aj = sps.csr_matrix((val, (r, col)), shape=(N, s * s))
            # diagonal congruence D F_j D (an exact equivalence): Clarabel can only scale a PSD
            # cone as a whole, so rows of very different size are evened out here
            diag = np.arange(s) * (s + 1)
            dk = np.sqrt(np.asarray(Aj[:, diag].multiply(Aj[:, diag]).sum(axis=0)).ravel() + np.diag(L0) ** 2)
            dk = 1.0 / np.sqrt(np.maximum(dk, 1e-6 * max(float(dk.max()), 1e-300)))
            mats.append((s, Aj @ sps.diags(np.outer(dk, dk).ravel()), L0 * np.outer(dk, dk)))
        if solver == "SDPA":
            return self._finish(lmis, *_solve_sdpa(c, mats))
        if form == "primal":
            x = cp.Variable(N)
            cons = []
            for s, Aj, L0 in mats:
                if s == 1:
                    cons.append(Aj.T @ x + L0.ravel() <= 0)
                else:
                    M = cp.reshape(Aj.T @ x, (s, s), order="F") + L0
                    cons.append((M + M.T) / 2 << 0)
            prob = cp.Problem(cp.Minimize(c @ x), cons)
        else:
            expr, obj = 0, 0
            for s, Aj, L0 in mats:
                if s == 1:
                    Z = cp.Variable(nonneg=True)
                    vz = cp.reshape(Z, (1,), order="F")
                else:
                    Z = cp.Variable((s, s), PSD=True)
                    vz = cp.vec(Z, order="F")
                expr = expr + Aj @ vz
                obj = obj + L0.ravel() @ vz
            con = expr == -c
            prob = cp.Problem(cp.Maximize(obj), [con])
        t0 = time.perf_counter()
        status = _solve(prob, solver)
        solve_s = time.perf_counter() - t0
        cands = []
        if status in ("optimal", "optimal_inaccurate"):
            if form == "primal":
                cands = [np.asarray(x.value, float)] if x.value is not None else []
            else:
                y = None if con.dual_value is None else np.asarray(con.dual_value, float).ravel()
                cands = [] if y is None else [y, -y]     # cvxpy's sign convention for equality multipliers
        return self._finish(lmis, status, solve_s, cands)

    def _finish(self, lmis, status: str, solve_s: float, cands: list) -> dict[str, Any]:
        """The result dict of :meth:`solve`: of the candidate solutions, the one whose LMIs are most negative."""
        out: dict[str, Any] = {"status": status, "solve_s": solve_s, "values": None}
        if status not in ("optimal", "optimal_inaccurate"):
            return out
        best = None
        for xv in cands:
            vals = self.unpack(xv)
            worst = max(float(np.linalg.eigvalsh(_symv(L)).max()) for L in lmis(vals))
            if best is None or worst < best[0]:
                best = (worst, vals)
        if best is not None:
            out["values"], out["max_eig"] = best[1], best[0]
        return out


#: SDPA's phases as the cvxpy status names the stages report. SDPA's primal is the LMI problem
#: itself (SeDuMi's dual): "pINF_dFEAS" is an infeasible LMI, "pFEAS_dINF" an unbounded one.
_SDPA_STATUS = {"pdOPT": "optimal", "pFEAS": "optimal_inaccurate", "dFEAS": "optimal_inaccurate",
                "pdFEAS": "optimal_inaccurate", "pdINF": "infeasible", "pINF_dFEAS": "infeasible",
                "dUNBD": "infeasible", "pFEAS_dINF": "unbounded", "pUNBD": "unbounded", "noINFO": "solver_error"}

#: SDPA's relative gap and feasibility tolerances (epsilonStar, epsilonDash). With its default
#: 1e-7 these LMIs end at pdFEAS with a relative gap of about 3e-7 (the same gains).
SDPA_TOLERANCE = 1e-6


@contextlib.contextmanager
def _c_stdout_to_stderr():
    """Send what C code writes to file descriptor 1 to 2 meanwhile (SDPA prints its diagnostics to stdout)."""
    import ctypes

    libc = ctypes.CDLL(None)
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        libc.fflush(None)
        os.dup2(saved, 1)
        os.close(saved)


def _solve_sdpa(c: np.ndarray, mats: list) -> tuple[str, float, list]:
    """min c^T x s.t. L0_j + sum_i x_i A_j[i] <= 0 by SDPA (sdpa-python), in SeDuMi's dual (LMI) form.

    The x are SeDuMi's free dual variables y, which SDPA's primal takes as they are (no split
    free variables, no conic slacks): its Schur complement is of the size of x, about 100-400
    here, where Clarabel's KKT system carries every PSD slack. Called below sdpa-python's
    ``sdpap.solve``, whose post-solve recomputation of the feasibility errors (ARPACK on every
    block) costs a fifth of the solver's own time. Returns the status, the solver time and
    ``[x]`` (empty on failure).
    """
    try:
        from sdpap.param import param
        from sdpap.sdpacall.sdpacall import get_backend_info, solve_sdpa
        from sdpap.symcone import SymCone
    except ImportError:
        raise LMIError("the SDPA solver needs the sdpa-python package: pip install 'tiltrotor-sitl[sdpa]' "
                       "(GPL-2.0), or design with Clarabel (--solver clarabel)") from None
    import scipy.sparse as sps

    lp = [(Aj, L0) for s, Aj, L0 in mats if s == 1]
    sd = [(s, Aj, L0) for s, Aj, L0 in mats if s > 1]
    rows = [Aj for Aj, _ in lp] + [(Aj + Aj[:, np.arange(s * s).reshape(s, s).T.ravel()]) / 2 for s, Aj, _ in sd]
    rhs = [-L0.ravel() for _, L0 in lp] + [-((L0 + L0.T) / 2).ravel() for _, _, L0 in sd]
    A = sps.hstack(rows, format="csc")                  # row i: vec F_i; SeDuMi's c - A^T y in K is -L(x) >= 0
    cone = SymCone(l=sum(L0.size for _, L0 in lp), s=tuple(s for s, _, _ in sd))
    option = param({"print": "no", "epsilonStar": SDPA_TOLERANCE, "epsilonDash": SDPA_TOLERANCE},
                   get_backend_info()["gmp"])
    t0 = time.perf_counter()
    try:
        with _c_stdout_to_stderr():
            _, y, _, info = solve_sdpa(A, sps.csc_matrix(-c[:, None]), sps.csc_matrix(np.concatenate(rhs)[:, None]),
                                       cone, option)
    except Exception as exc:   # numerical failures inside the backend
        return _solver_error(exc), time.perf_counter() - t0, []
    status = _SDPA_STATUS.get(info["phasevalue"], "solver_error")
    xs = [np.asarray(y.toarray(), float).ravel()] if status in ("optimal", "optimal_inaccurate") else []
    return status, time.perf_counter() - t0, xs


# ---------------------------------------------------------------------------- sampled-loop norm
def dsigma_max_sweep(A, B, C, D, thetas: np.ndarray) -> np.ndarray:
    """Largest singular value of C (e^(j theta) I - A)^-1 B + D at each theta = omega T."""
    n = A.shape[0]
    w, V = np.linalg.eig(A)
    Vi_B = np.linalg.solve(V, B)
    CV = C @ V
    out = np.empty(len(thetas))
    for i, th in enumerate(thetas):
        G = (CV / (np.exp(1j * th) - w)) @ Vi_B + D if n else D
        out[i] = np.linalg.svd(G, compute_uv=False)[0]
    return out


def dhinf_sweep(A, B, C, D, points: int = 20000) -> tuple[float, float]:
    """Sampled-loop ||H||_inf by a dense frequency sweep up to Nyquist, refined at the peak.

    theta = omega T on a grid uniform in log below 1e-3 and linear up to pi, then a golden
    section on the best bracket. Returns ``(norm, theta_peak)``; a lower bound of the norm.
    """
    A, B, C = (np.asarray(M, float) for M in (A, B, C))
    D = np.zeros((C.shape[0], B.shape[1])) if D is None else np.asarray(D, float)
    if np.max(np.abs(np.linalg.eigvals(A))) >= 1:
        return math.inf, math.nan
    th = np.unique(np.concatenate([[0.0], np.logspace(-6, -3, points // 10), np.linspace(1e-3, math.pi, points)]))
    s = dsigma_max_sweep(A, B, C, D, th)
    k = int(np.argmax(s))
    lo, hi = th[max(k - 1, 0)], th[min(k + 1, len(th) - 1)]
    f = lambda x: float(dsigma_max_sweep(A, B, C, D, np.array([x]))[0])
    g = (math.sqrt(5) - 1) / 2
    a, b = lo, hi
    c1, c2 = b - g * (b - a), a + g * (b - a)
    f1, f2 = f(c1), f(c2)
    for _ in range(60):
        if f1 > f2:
            b, c2, f2 = c2, c1, f1
            c1 = b - g * (b - a)
            f1 = f(c1)
        else:
            a, c1, f1 = c1, c2, f2
            c2 = a + g * (b - a)
            f2 = f(c2)
    best = max((s[k], th[k]), (f1, c1), (f2, c2))
    return float(best[0]), float(best[1])


def dhinf_norm(A, B, C, D=None, rtol: float = 1e-6, max_iter: int = 200) -> float:
    """Sampled-loop ||C (zI - A)^-1 B + D||_inf by bisection on the symplectic pencil.

    gamma is a singular value of G(e^(j theta)) iff e^(j theta) is a generalized eigenvalue
    of the pencil z L - M with, for R = gamma^2 I - D^T D, A_g = A + B R^-1 D^T C,
    L = [[I, -B R^-1 B^T], [0, A_g^T]], M = [[A_g, 0], [-C^T (I + D R^-1 D^T) C, I]]
    (the discrete Hamiltonian system of x_{k+1} = A x_k + B w_k and its adjoint). As in
    :func:`hinf_norm`, the lower bound rises to the peak of sigma_max at the midpoints of the
    unit-circle eigenvalues' angles until none is left. Returns ``inf`` when |eig(A)| >= 1.
    """
    A, B, C = (np.asarray(M, float) for M in (A, B, C))
    D = np.zeros((C.shape[0], B.shape[1])) if D is None else np.asarray(D, float)
    n = A.shape[0]
    if np.max(np.abs(np.linalg.eigvals(A))) >= 1:
        return math.inf
    poles = np.linalg.eigvals(A)
    cand = np.unique(np.concatenate([[0.0, math.pi], np.abs(np.angle(poles))]))
    lb = float(np.max(dsigma_max_sweep(A, B, C, D, cand)))
    eye_u, eye_y, eye_n = np.eye(D.shape[1]), np.eye(D.shape[0]), np.eye(n)
    for _ in range(max_iter):
        g = lb * (1 + 2 * rtol)
        Rinv = np.linalg.inv(g * g * eye_u - D.T @ D)
        Ag = A + B @ Rinv @ D.T @ C
        L = np.block([[eye_n, -B @ Rinv @ B.T], [np.zeros((n, n)), Ag.T]])
        M = np.block([[Ag, np.zeros((n, n))], [-C.T @ (eye_y + D @ Rinv @ D.T) @ C, eye_n]])
        ev = _scipy_linalg().eigvals(M, L)
        ev = ev[np.isfinite(ev)]
        on = ev[np.abs(np.abs(ev) - 1) < 1e-8]
        th = np.unique(np.abs(np.angle(on)))
        if th.size == 0:
            return lb
        mids = (th[:-1] + th[1:]) / 2 if th.size > 1 else th
        new = float(np.max(dsigma_max_sweep(A, B, C, D, np.concatenate([mids, th]))))
        if new <= lb * (1 + rtol):
            return lb
        lb = new
    return lb


# ---------------------------------------------------------------------------- discrete LMIs
def zregion_lmis(F: np.ndarray, G: np.ndarray, Q: np.ndarray, Y: np.ndarray, zr: ZRegion) -> list:
    """D1, D2, D3 of :class:`ZRegion` for F_cl = F + G K, Y = K Q, written on f = (z - 1)/T.

    D1 |z| < r1 is the disk |f + a| < a r1 (a = 1/T), i.e. F_cl Q F_cl^T / a + He(F_cl Q)
    + a (1 - r1^2) Q < 0, by a Schur complement [[He(X) + a(1 - r1^2) Q, X], [X^T, -a Q]] < 0
    with X = F_cl Q: the continuous half-plane LMI (3.19) plus an O(T) term. D2 |z - 1| < rho
    is (3.20) with centre 0 and radius rho/T on F_cl, D3 the cone (3.21) on F_cl. All three
    are exactly the z-plane conditions (congruences and Schur complements), but with margins
    of order 1 where the z-plane LMIs as printed have margins of order T.
    """
    a = zr.rate_hz
    X = F @ Q + G @ Y
    He, Sk = X + X.T, X - X.T
    r2 = zr.rho * a
    sp, cq = math.sin(zr.cone), math.cos(zr.cone)
    d1 = np.block([[He + a * (1 - zr.r_decay ** 2) * Q, X], [X.T, -a * Q]])
    d2 = np.block([[-r2 * Q, X], [X.T, -r2 * Q]])
    d3 = np.block([[sp * He, cq * Sk], [-cq * Sk, sp * He]])
    return [d1, d2, d3]


def dhinf_lmi(F, Gu, Gw, Cz, Duz, Dwz, Q, Y, mu, T):
    """Discrete bounded-real lemma on the rescaled model; < 0 implies sampled ||H||_inf < sqrt(mu).

    From the dual BRL [[-Q, A Q, B_w, 0], [., -Q, 0, Q C^T], [., ., -I, D^T], [., ., ., -mu I]] < 0
    with A = I + T F_cl, B_w = T G_w, by the congruence rows (1 + 2, 2) / sqrt(T) and
    Q -> T Q (all exact):

        [[He(X),      sqrt(T) X,  G_w,  (C Q)^T        ],
         [sqrt(T) X^T, -Q,        0,    sqrt(T) (C Q)^T],
         [G_w^T,       0,         -I,   D_wz^T          ],
         [C Q,   sqrt(T) C Q,     D_wz, -mu I           ]]

    with X = F Q + G_u Y, C Q = C_z Q + D_uz Y: the continuous lemma plus O(sqrt T) couplings.
    """
    n, nw, nz = F.shape[0], Gw.shape[1], Cz.shape[0]
    h = math.sqrt(T)
    X = F @ Q + Gu @ Y
    CQ = Cz @ Q + Duz @ Y
    Z = np.zeros
    return np.block([[X + X.T, h * X, Gw, CQ.T],
                     [h * X.T, -Q, Z((n, nw)), h * CQ.T],
                     [Gw.T, Z((nw, n)), -np.eye(nw), Dwz.T],
                     [CQ, h * CQ, Dwz, -mu * np.eye(nz)]])


@dataclass(frozen=True)
class H2Cost:
    """The sampled-loop H2 cost that selects a D-stable gain: disturbance columns of B_d to z = C_z x + D_uz u.

    ``columns`` index the generalized disturbance d (0, 1, 2: the forces on x, y, z).
    """

    columns: tuple
    Cz: np.ndarray
    Duz: np.ndarray
    name: str = "custom"

    def as_dict(self) -> dict[str, Any]:
        return {"name": self.name, "disturbance_columns": list(self.columns)}


FORCES, ALL_DISTURBANCES = (0, 1, 2), tuple(range(10))      # columns of B_d: the forces on x, y, z; all of d


def thesis_h2_cost(input_weight: float = 0.1, columns: tuple = FORCES) -> H2Cost:
    """The disturbances ``columns`` (default the forces on x, y, z) to the thesis's performance output (3.39)-(3.40).

    The printed D_uz weighs the rotors only through their sum (rows of the translational
    velocities), so ``input_weight`` I on the four inputs is appended: without it the
    differential thrust is free and the cost does not bound it. The D-stable default takes the
    forces; the H-infinity synthesis from an H2 gain takes ``ALL_DISTURBANCES``, its own input.
    """
    w = thesis_weights()
    m = w.Duz.shape[1]
    Cz = np.vstack([w.Cz, np.zeros((m, w.Cz.shape[1]))])
    Duz = np.vstack([w.Duz, input_weight * np.eye(m)])
    what = "forces on x, y, z" if tuple(columns) == FORCES else \
        "all of d" if tuple(columns) == ALL_DISTURBANCES else f"d columns {list(columns)}"
    return H2Cost(tuple(columns), Cz, Duz, f"thesis (3.39)-(3.40) outputs + {input_weight:g} I on u, {what}")


def dh2_norm(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> float:
    """Sampled-loop H2 norm of x_{k+1} = A x_k + B w_k, z_k = C x_k: sqrt(trace C W C^T), W = A W A^T + B B^T.

    Returns ``inf`` when |eig(A)| >= 1.

    >>> round(dh2_norm(np.array([[0.5]]), np.array([[1.0]]), np.array([[2.0]])), 6)   # 2 / sqrt(1 - 0.25)
    2.309401
    """
    if np.max(np.abs(np.linalg.eigvals(A))) >= 1:
        return math.inf
    W = _scipy_linalg().solve_discrete_lyapunov(A, B @ B.T)
    return math.sqrt(max(float(np.trace(C @ W @ C.T)), 0.0))


def dh2_lmis(F, Gu, Gw, Cz, Duz, Q, Y, W, T) -> list:
    """Sampled-loop H2 bound on the rescaled model: both LMIs <= 0 imply ||H||_2^2 <= trace W.

    With A = I + T F_cl, B_w = T G_w and X = F Q + G_u Y: A Q A^T - Q + B_w B_w^T <= 0 divided by
    T is He(X) + T X Q^-1 X^T + T G_w G_w^T <= 0, by a Schur complement
    [[He(X) + T G_w G_w^T, sqrt(T) X], [sqrt(T) X^T, -Q]] <= 0; then Q bounds the controllability
    Gramian and [[W, C Q], [(C Q)^T, Q]] >= 0 (C Q = C_z Q + D_uz Y) gives
    ||H||_2^2 = trace C W_c C^T <= trace W.
    """
    h = math.sqrt(T)
    X = F @ Q + Gu @ Y
    CQ = Cz @ Q + Duz @ Y
    gram = np.block([[X + X.T + T * (Gw @ Gw.T), h * X], [h * X.T, -Q]])
    return [gram, -np.block([[W, CQ], [CQ.T, Q]])]


@dataclass(frozen=True)
class NoiseBound:
    """Bound on the control response to the estimation error (noise-aware designs).

    The LKFUI's steady error e (covariance ``cov`` on the states ``states`` of x) enters the
    law as u = K (x + E e). Imposed: c^2 E cov E^T <= Q and [[du_i^2, Y_i], [Y_i^T, Q]] >= 0,
    i.e. |K_i E e| <= du_i for every e in the ellipsoid e^T cov^-1 e <= c^2 (the peak of the
    feed-through K E, the high-frequency limit of e -> u, over c-sigma errors).
    """

    states: tuple
    cov: np.ndarray
    du: np.ndarray
    c: float = 3.0

    def as_dict(self) -> dict[str, Any]:
        return {"states": list(self.states), "sigma": np.sqrt(np.diag(self.cov)).tolist(),
                "du": np.asarray(self.du, float).tolist(), "c": float(self.c)}

    def peaks(self, K: np.ndarray) -> np.ndarray:
        """max |K_i E e| over the c-sigma ellipsoid, per input (the bound that was imposed)."""
        KE = np.asarray(K)[:, list(self.states)]
        return self.c * np.sqrt(np.einsum("ij,jk,ik->i", KE, self.cov, KE))

    def holds(self, K: np.ndarray, rtol: float = 1e-6) -> bool:
        """Whether every :meth:`peaks` of ``K`` is within ``du`` (up to ``rtol``, the solver's slack)."""
        return bool(np.all(self.peaks(K) <= np.asarray(self.du, float) * (1 + rtol)))

    def gain_lmis(self, K: np.ndarray) -> list:
        """LMIs (<= 0) affine in the gain K that hold iff every :meth:`peaks` is within ``du``.

        max |K_i E e| over e^T cov^-1 e <= c^2 is |K_i E L| with L L^T = c^2 cov (Cauchy-Schwarz, attained),
        so each is [[du_i^2, K_i E L], [(K_i E L)^T, I]] >= 0 (a Schur complement): exact, with no
        Lyapunov matrix in it.
        """
        KEL = np.asarray(K)[:, list(self.states)] @ (self.c * np.linalg.cholesky(self.cov))
        k = KEL.shape[1]
        return [-np.block([[np.array([[float(d) ** 2]]), KEL[i:i + 1]], [KEL[i:i + 1].T, np.eye(k)]])
                for i, d in enumerate(np.asarray(self.du, float))]


def _dlqr_coordinates(dm: DiscreteModel, r_decay: float, S: np.ndarray, R: np.ndarray) -> np.ndarray:
    """x = T_0 x~ with T_0 = diag(S) chol(P^-1), P the DARE solution of the r-scaled balanced pair."""
    Sb = np.diag(S)
    Ab = np.linalg.solve(Sb, dm.A @ Sb)
    Bb = np.linalg.solve(Sb, dm.B_u @ np.diag(R))
    P = _scipy_linalg().solve_discrete_are(Ab / r_decay, Bb / r_decay, np.eye(len(S)), np.eye(len(R)))
    return Sb @ recentre(np.linalg.inv(_symv(P)))


def _balanced_coordinates(Acl, Bw, Ccl) -> np.ndarray:
    """Balanced realisation of the closed loop d -> z (equal diagonal Gramians): x = T x~."""
    n = Acl.shape[0]
    Wc = _scipy_linalg().solve_discrete_lyapunov(Acl, Bw @ Bw.T + 1e-12 * np.eye(n))
    Wo = _scipy_linalg().solve_discrete_lyapunov(Acl.T, Ccl.T @ Ccl + 1e-12 * np.eye(n))
    Lc, Lo = recentre(Wc), recentre(Wo)
    _, s, Vt = np.linalg.svd(Lo.T @ Lc)
    return Lc @ Vt.T @ np.diag(s ** -0.5)


def _gain(vals: dict, Rm: np.ndarray, Tm: np.ndarray) -> np.ndarray:
    """The gain K = R Y Q^-1 T^-1 on the original states of a solution (Q, Y = K~ Q) posed in x = T x~, u = R u~."""
    return Rm @ vals["Y"] @ np.linalg.inv(vals["Q"]) @ np.linalg.inv(Tm)


def _certificate(lmis_of_q, n: int, solver: str, trace_cap: float | None = None, form: str = "dual") -> dict:
    """Max-margin certificate of a fixed gain: Q with every ``lmis_of_q(Q)`` <= -t I, max t (``_DualSDP.solve``).

    ``trace_cap`` adds trace Q <= cap, the normalisation of LMIs homogeneous in Q.
    """
    prog = _DualSDP()
    prog.sym("Q", n)
    prog.scalar("t")

    def lmis(v):
        L = [M + v["t"] * np.eye(M.shape[0]) for M in lmis_of_q(v["Q"])]
        return L + ([np.array([[np.trace(v["Q"]) - trace_cap]])] if trace_cap is not None else [])

    return prog.solve(lmis, lambda v: -v["t"], solver, form=form)


class _BalancedHinf:
    """The sampled-loop bounded-real lemma posed in the balanced realisation of the closed loop under ``K``.

    Equal Gramians of d -> z (:func:`_balanced_coordinates`; the disturbance columns of B_d span seven
    decades, through the servo inertias, and no other coordinates gave Clarabel a solvable problem), the
    disturbance and output scaled by scalars so that their blocks are of the size of F's, and mu
    normalised so that mu = 1 is the gamma ``g0``. ``lmi(Q, Y, mu)`` is :func:`dhinf_lmi` there and
    :meth:`gamma` turns mu back into the certified bound.
    """

    def __init__(self, dm: DiscreteModel, hinf: tuple, K: np.ndarray, Rm: np.ndarray, g0: float):
        Bw, Cz, Duz, self.Dwz = hinf
        self.T_s = dm.T
        self.Tm = _balanced_coordinates(dm.A + dm.B_u @ K, Bw, Cz + Duz @ K)
        self.Ti = np.linalg.inv(self.Tm)
        self.Fc, self.Gc = self.Ti @ dm.F @ self.Tm, self.Ti @ dm.G_u @ Rm
        self.Gwc, self.Czc, self.Duc = self.Ti @ (Bw * dm.rate_hz), Cz @ self.Tm, Duz @ Rm
        nf = np.linalg.norm(self.Fc, 2)
        self.sw = np.linalg.norm(self.Gwc, 2) / math.sqrt(nf)
        self.sz = math.sqrt(nf) / max(np.linalg.norm(self.Czc, 2), 1e-300)
        self.mus = (g0 * self.sz / self.sw) ** 2

    def lmi(self, Q, Y, mu):
        sw, sz = self.sw, self.sz
        return dhinf_lmi(self.Fc, self.Gc, self.Gwc / sw, sz * self.Czc, sz * self.Duc, self.Dwz * (sz / sw), Q, Y,
                         self.mus * mu, self.T_s)

    def gamma(self, mu: float) -> float:
        return math.sqrt(max(self.mus * mu, 0.0)) * self.sw / self.sz


def _alternating_hinf_stage(dm: DiscreteModel, zr: ZRegion, zregion: ZRegion, noise: NoiseBound | None, hinf: tuple,
                            K: np.ndarray, Rm: np.ndarray, rounds: int, margin: float, solver: str,
                            record, label: str = "noise bound") -> tuple[np.ndarray, float, str]:
    """The H-infinity gain (within ``noise`` if given): certificates and gain alternated from the gain ``K``.

    Each round, in the balanced realisation of the current closed loop (:class:`_BalancedHinf`):
    (a) separate certificates for the current gain, the z-region's (max margin, trace Q <= n) and
    the bounded-real lemma's at 1.1 times the current squared norm (max margin); (b) with both
    fixed, the gain and mu: min mu subject to the region LMIs and the lemma <= -``margin`` I,
    both affine in K, and :meth:`NoiseBound.gain_lmis` when ``noise`` is given. Separate
    certificates remove the conservatism of a common one; the noise bound is exact in K. A gain is
    verified when it is in the z-region, within the bound and its sampled-loop norm is below the
    certified one; of the verified gains, the lowest norm from a step the solver reports
    ``optimal`` is returned (any verified one if none is), with its certified gamma and that step's
    status. Stages are recorded as ``"<label> k: ..."``.
    """
    n, m = dm.B_u.shape
    Bw, Cz, Duz, Dwz = hinf
    best, status = None, "not_solved"
    h = dhinf_norm(dm.A + dm.B_u @ K, Bw, Cz + Duz @ K, Dwz)      # of the current gain
    for k in range(rounds):
        bal = _BalancedHinf(dm, hinf, K, Rm, h)
        Kc = np.linalg.solve(Rm, K @ bal.Tm)
        res = _certificate(lambda Q: zregion_lmis(bal.Fc, bal.Gc, Q, Kc @ Q, zr), n, solver, trace_cap=n)
        record(f"{label} {k + 1}: region certificate", res)
        res_h = _certificate(lambda Q: [bal.lmi(Q, Kc @ Q, 1.1)], n, solver, form="primal")
        record(f"{label} {k + 1}: H-infinity certificate", res_h)
        if res["values"] is None or res_h["values"] is None:
            break
        QR, QH = res["values"]["Q"], res_h["values"]["Q"]
        prog = _DualSDP()
        prog.full("K", m, n)
        prog.scalar("mu")

        def lmis(v, bal=bal, QR=QR, QH=QH):
            L = [M + margin * np.eye(2 * n) for M in zregion_lmis(bal.Fc, bal.Gc, QR, v["K"] @ QR, zr)]
            H = bal.lmi(QH, v["K"] @ QH, v["mu"])
            bound = noise.gain_lmis(Rm @ v["K"] @ bal.Ti) if noise is not None else []
            return L + [H + margin * np.eye(H.shape[0])] + bound

        res = prog.solve(lmis, lambda v: v["mu"], solver, form="primal")
        status = res["status"]
        if res["values"] is None:
            record(f"{label} {k + 1}: gain", res)
            break
        Kn = Rm @ res["values"]["K"] @ bal.Ti
        bound = bal.gamma(res["values"]["mu"])
        hn = dhinf_norm(dm.A + dm.B_u @ Kn, Bw, Cz + Duz @ Kn, Dwz)
        ok = (zregion.contains(np.linalg.eigvals(dm.A + dm.B_u @ Kn)) and hn <= bound * (1 + 1e-6)
              and (noise is None or noise.holds(Kn)))
        record(f"{label} {k + 1}: gain", res, gamma=bound, hinf=hn)
        if not ok:
            break
        rank = (status != "optimal", hn)           # a step the solver reports optimal first, then the lower norm
        if best is None or rank < best[3]:
            best = (Kn, bound, status, rank)
        K, h = Kn, hn
    if best is None:
        raise LMIError(f"no verified H-infinity gain from the {label} rounds (last status {status})")
    return best[0], best[1], best[2]


def _noise_gain_stage(dm: DiscreteModel, zr: ZRegion, zregion: ZRegion, noise: NoiseBound, K: np.ndarray,
                      Tm: np.ndarray, Rm: np.ndarray, rounds: int, solver: str, record) -> tuple[np.ndarray, str]:
    """The in-region gain nearest the region's centre whose response to the estimation error is within ``noise``.

    Alternates, at most ``rounds`` times: (a) the max-margin certificate Q of the current gain
    (its z-region LMIs with Y = K Q, trace Q <= n), recentred to Q = I; (b) with that certificate
    fixed, the gain itself: the region LMIs <= -t I, now affine in K, and
    :meth:`NoiseBound.gain_lmis`, exact in K, max t. A certificate fixed instead of a Lyapunov
    matrix shared with the error ellipsoid (``c^2 E cov E^T <= Q``): that coupling shrank the
    gains far below the bound. Stops at the first gain in the z-region within the bound
    (t > 0). Returns the gain and the last status; :class:`LMIError` when none is found.
    """
    n, m = dm.B_u.shape
    F, Gu = dm.F, dm.G_u
    status = "not_solved"
    for k in range(rounds):
        Ti = np.linalg.inv(Tm)
        Fc, Gc = Ti @ F @ Tm, Ti @ Gu @ Rm
        Kc = np.linalg.solve(Rm, K @ Tm)
        res = _certificate(lambda Q: zregion_lmis(Fc, Gc, Q, Kc @ Q, zr), n, solver, trace_cap=n)
        record(f"noise bound {k + 1}: certificate", res, t=None if res["values"] is None else res["values"]["t"])
        if res["values"] is None:
            break
        Tm = Tm @ recentre(res["values"]["Q"])
        Ti = np.linalg.inv(Tm)
        Fc, Gc, eye = Ti @ F @ Tm, Ti @ Gu @ Rm, np.eye(n)
        prog = _DualSDP()
        prog.full("K", m, n)
        prog.scalar("t")

        def lmis(v, Fc=Fc, Gc=Gc, Ti=Ti):
            return ([M + v["t"] * np.eye(2 * n) for M in zregion_lmis(Fc, Gc, eye, v["K"], zr)]
                    + noise.gain_lmis(Rm @ v["K"] @ Ti))

        res = prog.solve(lmis, lambda v: -v["t"], solver)
        status = res["status"]
        if res["values"] is None:
            record(f"noise bound {k + 1}: gain", res)
            break
        Kn = Rm @ res["values"]["K"] @ Ti
        inside = zregion.contains(np.linalg.eigvals(dm.A + dm.B_u @ Kn))
        record(f"noise bound {k + 1}: gain", res, t=res["values"]["t"])
        if inside:
            K = Kn
        if inside and noise.holds(Kn) and res["values"]["t"] > 0:
            return K, status
    raise LMIError(f"no gain in the z-region within the noise bound (last status {status})")


def _h2_stage(dm: DiscreteModel, zr: ZRegion, zregion: ZRegion, cost: H2Cost, Tm: np.ndarray, Rm: np.ndarray,
              rounds: int, solver: str, record, margin: float = 1e-6) -> tuple[np.ndarray, float, float, str]:
    """The D-stable gain of least sampled-loop H2 cost bound: one certificate Q for the z-region and the cost.

    min trace W subject to :func:`zregion_lmis` and :func:`dh2_lmis` (the Gramian one) <= -``margin`` I,
    in the certificate coordinates of the max-margin stage (``Tm``), the disturbance and the output
    scaled by scalars (the gain does not change) so that T G_w G_w^T has norm 0.1 and [C_z D_uz] unit
    Frobenius norm. Recentred on Q and repeated while the status is not ``optimal`` or the gain
    is not in the z-region. Returns the gain, its certified and verified (:func:`dh2_norm`) H2
    norms and the status; :class:`LMIError` when no gain is in the region.
    """
    n, m = dm.B_u.shape
    cols = list(cost.columns)
    best, status = None, "not_solved"
    for k in range(rounds):
        Ti = np.linalg.inv(Tm)
        Fc, Gc = Ti @ dm.F @ Tm, Ti @ dm.G_u @ Rm
        Gw, Czc, Duc = Ti @ dm.G_d[:, cols], cost.Cz @ Tm, cost.Duz @ Rm
        sw = math.sqrt(0.1 / dm.T) / np.linalg.norm(Gw, 2)
        sz = 1.0 / np.linalg.norm(np.hstack([Czc, Duc]))
        prog = _DualSDP()
        prog.sym("Q", n)
        prog.full("Y", m, n)
        prog.sym("W", Czc.shape[0])

        def lmis(v, Fc=Fc, Gc=Gc, Gw=sw * Gw, Czc=sz * Czc, Duc=sz * Duc):
            region = zregion_lmis(Fc, Gc, v["Q"], v["Y"], zr)
            gram, cost_lmi = dh2_lmis(Fc, Gc, Gw, Czc, Duc, v["Q"], v["Y"], v["W"], dm.T)
            return [M + margin * np.eye(M.shape[0]) for M in region + [gram]] + [cost_lmi]

        res = prog.solve(lmis, lambda v: np.trace(v["W"]), solver)
        status = res["status"]
        vals = res["values"]
        if vals is None:
            record(f"min H2 {k + 1}", res)
            break
        K = _gain(vals, Rm, Tm)
        Acl = dm.A + dm.B_u @ K
        bound = math.sqrt(max(float(np.trace(vals["W"])), 0.0)) / (sw * sz)
        h2 = dh2_norm(Acl, dm.B_d[:, cols], cost.Cz + cost.Duz @ K)
        ok = zregion.contains(np.linalg.eigvals(Acl)) and h2 <= bound * (1 + 1e-6)
        record(f"min H2 {k + 1}", res, h2_bound=bound, h2=h2)
        if ok and (best is None or h2 < best[2]):
            best = (K, bound, h2)
        if ok and status == "optimal":
            break
        Tm = Tm @ recentre(vals["Q"])
    if best is None:
        raise LMIError(f"no gain in the z-region with a certified H2 cost (last status {status})")
    return best[0], best[1], best[2], status


def synthesize_discrete(dm: DiscreteModel, zregion: ZRegion, hinf: tuple | None = None,
                        noise: NoiseBound | None = None, h2: H2Cost | None = None, *, tighten: float = 2e-3,
                        rounds: int = 4,
                        min_rounds: int = 2, hinf_margin: float = 1e-2, hinf_rounds: int = 1, noise_rounds: int = 3,
                        alternation_rounds: int = 5, solver: str = "CLARABEL", verbose: bool = False) -> dict[str, Any]:
    """Sampled-loop D-stable / H-infinity synthesis on the rescaled model (section notes below).

    Stages (each solved through the conic dual, :class:`_DualSDP`):

    1. coordinates: diagonal balancing (:func:`balance`) of (F, G_u), then the Cholesky factor
       of the inverse DARE solution of the r_decay-scaled pair (a decay-alpha LQR), so that the
       first problem is posed where an in-D1 certificate is I;
    2. max-margin: every z-region LMI (:func:`zregion_lmis`) <= -t I, trace Q <= n (not Q <= I:
       the margin is then limited by the LMIs, not by the normalisation), max t; recentred on
       chol(Q) and repeated (at least ``min_rounds`` times: the first certificate is barely
       inside, the recentred problem centres the gain) until the solver reports ``optimal``
       with the gain in the region;
    3. H-infinity: min mu subject to (:func:`dhinf_lmi`) and the region LMIs <= -hinf_margin I,
       in the balanced realisation of the current closed loop d -> z (equal Gramians: the
       disturbance columns of B_d span seven decades, through the servo inertias, and no
       other coordinates gave Clarabel a solvable problem), the disturbance and output scaled
       by scalars so that their blocks are of the size of F's; posed in the primal form
       (the dual fails numerically here); repeated from each new gain's balanced realisation
       while the status is not ``optimal`` or the gain does not verify.

    ``noise`` adds, after stage 2 for D-stable, :func:`_noise_gain_stage`, and after stage 3 for
    H-infinity, ``noise_rounds`` of :func:`_alternating_hinf_stage`. ``h2`` selects, after stage 2,
    the in-region gain of least H2 cost (:func:`_h2_stage`) instead of the max-margin one; for
    H-infinity, stage 3 is then replaced by ``alternation_rounds`` of :func:`_alternating_hinf_stage`
    from that gain (separate certificates, every step ``optimal``), within ``noise`` when given
    (the start need not be: each gain step imposes the bound).
    Returns ``K`` (u = K x on the original 24 states), ``gamma`` (the certified bound, None for
    D-stable), ``h2`` and ``h2_bound`` (verified and certified H2 norms of a D-stable gain, None
    otherwise), ``status``, ``solve_s``, ``stages``.
    """
    if h2 is not None and noise is not None and hinf is None:
        raise ValueError("the H2 selection with a noise bound is for H-infinity (its alternation keeps the bound)")
    n, m = dm.B_u.shape
    zr = zregion.tightened(tighten)
    F, Gu = dm.F, dm.G_u
    S, R = balance(F, Gu)
    Rm = np.diag(R)
    Tm = _dlqr_coordinates(dm, zr.r_decay, S, R)
    stages: list[dict[str, Any]] = []

    def record(name, res, **extra):
        rec = {"stage": name, "status": res["status"], "solve_s": round(res["solve_s"], 3)}
        rec.update({k: (None if v is None else float(v)) for k, v in extra.items()})
        stages.append(rec)
        if verbose:
            print(rec, flush=True)

    def inside(K):
        return zregion.contains(np.linalg.eigvals(dm.A + dm.B_u @ K))

    best_K, status = None, "not_solved"
    for k in range(rounds):
        Ti = np.linalg.inv(Tm)
        Fc, Gc = Ti @ F @ Tm, Ti @ Gu @ Rm
        cap = float(n)
        prog = _DualSDP()
        prog.sym("Q", n)
        prog.full("Y", m, n)
        prog.scalar("t")

        def lmis(v, Fc=Fc, Gc=Gc, cap=cap):
            L = [M + v["t"] * np.eye(M.shape[0]) for M in zregion_lmis(Fc, Gc, v["Q"], v["Y"], zr)]
            L.append(np.array([[np.trace(v["Q"]) - cap]]))
            return L

        res = prog.solve(lmis, lambda v: -v["t"], solver)
        vals = res["values"]
        if vals is None:
            record(f"max-margin {k + 1}", res)
            break
        K = _gain(vals, Rm, Tm)
        ok = inside(K)
        record(f"max-margin {k + 1}", res, t=vals["t"])
        status = res["status"]
        if ok:
            best_K = K
        Tm = Tm @ recentre(vals["Q"])
        if ok and status == "optimal" and vals["t"] > 0 and k >= min_rounds - 1:
            break
    if best_K is None:
        raise LMIError(f"no gain in the z-region (last status {status})")
    out = {"K": best_K, "gamma": None, "h2": None, "h2_bound": None, "status": status, "stages": stages}
    if noise is not None and hinf is None:
        out["K"], out["status"] = _noise_gain_stage(dm, zr, zregion, noise, best_K, Tm, Rm, rounds, solver, record)
    if h2 is not None:          # with a noise bound (H-infinity) the start need not hold it
        out["K"], out["h2_bound"], out["h2"], out["status"] = _h2_stage(dm, zr, zregion, h2, Tm, Rm, rounds, solver,
                                                                        record)
    if hinf is not None and h2 is not None:
        K, gamma, status = _alternating_hinf_stage(dm, zr, zregion, noise, hinf, out["K"], Rm, alternation_rounds,
                                                   hinf_margin / 100, solver, record,
                                                   label="alternation" if noise is None else "noise bound")
        out.update(K=K, gamma=gamma, status=status, h2=None, h2_bound=None)
    elif hinf is not None:
        Bw, Cz, Duz, Dwz = hinf
        K0 = best_K
        g0 = dhinf_norm(dm.A + dm.B_u @ K0, Bw, Cz + Duz @ K0, Dwz)
        status = "not_solved"
        best = None
        K = K0
        for k in range(hinf_rounds):
            bal = _BalancedHinf(dm, hinf, K, Rm, g0)
            prog = _DualSDP()
            prog.sym("Q", n)
            prog.full("Y", m, n)
            prog.scalar("mu")

            def lmis(v, bal=bal):
                L = [M + hinf_margin * np.eye(M.shape[0]) for M in zregion_lmis(bal.Fc, bal.Gc, v["Q"], v["Y"], zr)]
                return L + [bal.lmi(v["Q"], v["Y"], v["mu"])]

            res = prog.solve(lmis, lambda v: v["mu"], solver, form="primal")
            vals = res["values"]
            if vals is None:
                record(f"min gamma {k + 1}", res)
                break
            K = _gain(vals, Rm, bal.Tm)
            bound = bal.gamma(vals["mu"])
            h = dhinf_norm(dm.A + dm.B_u @ K, Bw, Cz + Duz @ K, Dwz)
            ok = inside(K) and h <= bound * (1 + 1e-6)
            record(f"min gamma {k + 1}", res, gamma=bound, hinf=h)
            status = res["status"]
            if ok and (best is None or h < best[1]):
                best = (K, h, bound)
            if not ok:
                K = best[0] if best is not None else K0
            g0 = dhinf_norm(dm.A + dm.B_u @ K, Bw, Cz + Duz @ K, Dwz)
            if ok and status == "optimal":
                break
        if best is None:
            raise LMIError(f"no verified H-infinity gain in the z-region (last status {status})")
        out.update(K=best[0], gamma=best[2], status=status)
        if noise is not None:
            K, gamma, status = _alternating_hinf_stage(dm, zr, zregion, noise, hinf, best[0], Rm, noise_rounds,
                                                       hinf_margin / 100, solver, record)
            out.update(K=K, gamma=gamma, status=status)
    out["solve_s"] = sum(s["solve_s"] for s in stages)
    return out


def _finish_discrete(dm: DiscreteModel, region: Region, zr: ZRegion, out, kind, weights=None, hinf_data=None,
                     noise=None, h2_cost=None) -> Design:
    K = out["K"]
    Acl = dm.A + dm.B_u @ K
    z = np.linalg.eigvals(Acl)
    z = z[np.lexsort((z.imag, -np.abs(z)))]
    ok = zr.contains(z)
    hn = hs = None
    if hinf_data is not None:
        Bw, Cz, Duz, Dwz = hinf_data
        hn = dhinf_norm(Acl, Bw, Cz + Duz @ K, Dwz)
        hs = dhinf_sweep(Acl, Bw, Cz + Duz @ K, Dwz)[0]
    if out["status"] != "optimal":
        warnings.warn(f"LMI solver status {out['status']!r} in the final stage; the gain was verified "
                      f"independently (in region: {ok})", RuntimeWarning, stacklevel=3)
    return Design(K=K, poles=z, in_region=ok, gamma_tilde=out["gamma"], hinf=hn, solve_s=out["solve_s"],
                  status=out["status"], region=region, weights=weights, kind=kind, stages=out["stages"],
                  discrete=True, rate_hz=dm.rate_hz, z_region=zr, hinf_sweep=hs, noise=noise, h2_cost=h2_cost,
                  h2=out.get("h2"), h2_bound=out.get("h2_bound"))


def design_dstable_discrete(lin24, region: Region = THESIS_REGION, rate_hz: float = 100.0,
                            cone_rule: str = "inner", noise: NoiseBound | None = None,
                            h2: H2Cost | None = None, **kw) -> Design:
    """Sampled-loop D-stable gain at ``rate_hz``: the z-region of ``region`` (:class:`ZRegion`).

    The model is :func:`discretize` (ZOH, accumulators); the LMIs are (3.19)-(3.21) carried to
    the z-plane (:func:`zregion_lmis`). The gain is the max-margin one, or with ``h2`` (e.g.
    :func:`thesis_h2_cost`) the in-region gain of least H2 cost; ``noise`` adds the :class:`NoiseBound`.
    """
    dm = discretize(lin24, rate_hz)
    zr = ZRegion.from_s_region(region, rate_hz, cone_rule)
    out = synthesize_discrete(dm, zr, None, noise, h2, **kw)
    return _finish_discrete(dm, region, zr, out, "dstable", noise=noise, h2_cost=h2)


#: The H-infinity route from the least-H2 gain: its solver and rounds (``synthesize_discrete`` keywords).
H2_ROUTE = {"solver": "SDPA", "min_rounds": 1, "alternation_rounds": 4}


def design_hinf_discrete(lin24, region: Region = THESIS_REGION, weights: HinfWeights | None = None,
                         rate_hz: float = 100.0, cone_rule: str = "inner", noise: NoiseBound | None = None,
                         h2: H2Cost | None = None, **kw) -> Design:
    """Sampled-loop D-stable H-infinity gain: z-region LMIs with the discrete bounded-real lemma.

    The weights (3.39)-(3.40) act on the sampled performance output z_k = C_z x_k + D_uz u_k
    + D_wz d_k with the disturbance held over each period (ZOH, B_d of :func:`discretize`).
    ``hinf`` is verified by :func:`dhinf_norm` and ``hinf_sweep`` by :func:`dhinf_sweep`. With
    ``h2`` (``tiltrotor design hinf --discrete``, the default: :func:`thesis_h2_cost` of ``ALL_DISTURBANCES``)
    the synthesis starts from that least-H2 D-stable gain (after one max-margin round) and
    alternates separate certificates and the gain four times (:func:`synthesize_discrete`) instead
    of the common-certificate stage, solved by SDPA (:data:`H2_ROUTE`; every stage's unknowns are
    few, its Schur complement small).
    """
    if h2 is not None:
        kw = {**H2_ROUTE, **kw}
    w = weights or thesis_weights()
    dm = discretize(lin24, rate_hz)
    zr = ZRegion.from_s_region(region, rate_hz, cone_rule)
    data = (dm.B_d, w.Cz, w.Duz, w.Dwz)
    out = synthesize_discrete(dm, zr, data, noise, h2, **kw)
    return _finish_discrete(dm, region, zr, out, "hinf", w, data, noise)
