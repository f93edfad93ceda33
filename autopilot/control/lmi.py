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
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dynamics.kinematics import wrap_angle
import scipy.linalg as sla

__all__ = [
    "Region", "THESIS_REGION", "HinfWeights", "thesis_weights", "Design", "LMIError",
    "dregion_lmis", "hinf_lmi", "balance", "max_margin", "feasible", "recentre", "synthesize",
    "design_dstable", "design_hinf", "in_region", "region_margins", "hinf_norm",
    "sigma_max_sweep", "closed_loop", "linear_feedforward", "linear_control",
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
    _, (d, _) = sla.matrix_balance(Mb, permute=False, separate=True)
    S = d[:n] / d[n:].mean()
    R = R * d[n:] / d[n:].mean()
    return S, R


# ---------------------------------------------------------------------------- solving
def _solve(prob, solver: str = "CLARABEL", **opts) -> str:
    try:
        prob.solve(solver=solver, **opts)
    except Exception as exc:  # cvxpy.error.SolverError and numerical failures
        return f"solver_error: {type(exc).__name__}: {exc}".splitlines()[0]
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

    def summary(self) -> dict[str, Any]:
        """The ``--json`` view: K, poles ([re, im] pairs), in_region, hinf, solve_s and extras."""
        return {"kind": self.kind, "K": np.asarray(self.K).tolist(),
                "poles": [[float(p.real), float(p.imag)] for p in self.poles],
                "in_region": bool(self.in_region), "hinf": None if self.hinf is None else float(self.hinf),
                "gamma_tilde": None if self.gamma_tilde is None else float(self.gamma_tilde),
                "solve_s": float(self.solve_s), "status": self.status, "region": self.region.as_dict()}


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
    _, (s, _) = sla.matrix_balance(A, permute=False, separate=True)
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
