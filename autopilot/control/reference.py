"""Smooth reference trajectories for the nonlinear cascade controllers.

The input-output feedback linearisation of Almeida Neto (UFMG 2014, ch. 4)
needs the reference position and several of its time derivatives as
feed-forward, so the references generated here are smooth piecewise
polynomials: C³ in position with minimum-snap legs (the default), C² with
minimum-jerk legs (their jerk jumps where they leave or reach a rest). The module also gives the thesis scenarios:

* the square path of section 4.4.1 (2.5 m per side, 5 s per side, yaw
  along the path), see :func:`square_path`;
* the constant-velocity straight line of section 4.4.3 (5 cm/s on x, y and
  z for the inverted pendulum), see :func:`line_path`.

All quantities are in the ENU frame: ``pos`` in metres, ``psi`` in radians
measured about +z from +x. Evaluation is cheap (a bisection, one small
matrix-vector product and a few scalar operations), because it runs at
100 Hz inside the autopilot.

Path shapes
-----------
``mode="rest"`` (default)
    Each leg between two waypoints is an independent rest-to-rest polynomial:
    the septic ``35s⁴ - 84s⁵ + 70s⁶ - 20s⁷`` (``order="snap"``, the
    minimum-snap solution with zero velocity, acceleration and jerk at both
    ends) or the quintic ``10s³ - 15s⁴ + 6s⁵`` (``order="jerk"``, minimum
    jerk, zero velocity and acceleration at both ends). The vehicle stops at
    every waypoint.
``mode="pass"``
    One global minimum-snap (degree 7) or minimum-jerk (degree 5) spline
    through the waypoints, starting and ending at rest. With the segment times
    fixed, minimising the integral of the squared snap (jerk) gives
    polynomials of degree 7 (5) that are C⁶ (C⁴) at the interior waypoints;
    they are found by solving one linear system. A waypoint with a hold time
    is a stop: the spline is split there into independent pieces. Like any
    such spline it can overshoot between sharp corners (it is not confined
    to the straight legs); use ``"rest"`` where the corridor matters.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass
from typing import Literal, Sequence

import numpy as np

from dynamics.jit import entry_on_first_call, kernel
from dynamics.kinematics import wrap_angle

__all__ = [
    "Reference",
    "Trajectory",
    "from_waypoints",
    "square_path",
    "line_path",
]

# Coefficients stored per piece, in normalised time s in [0, 1]: up to degree 8
# (the ramps of line_path integrate a septic).
_NCOEF = 9
# Derivatives reported: pos, vel, acc, jerk, snap.
_NDER = 5
_EXPS = np.arange(_NCOEF, dtype=float)
# Horizontal displacement below which a leg has no heading of its own [m].
_HEADING_EPS = 1e-9

# Rest-to-rest profiles sigma(s), sigma(0) = 0, sigma(1) = 1, ascending powers.
_SEPTIC = np.array([0.0, 0.0, 0.0, 0.0, 35.0, -84.0, 70.0, -20.0, 0.0])
_QUINTIC = np.array([0.0, 0.0, 0.0, 10.0, -15.0, 6.0, 0.0, 0.0, 0.0])
# Integral of the septic from 0 to s (velocity ramp 0 -> 1, area 1/2).
_SEPTIC_INT = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 7.0, -14.0, 10.0, -2.5])

YawMode = Literal["fixed", "along_path", "step"]
PathOrder = Literal["snap", "jerk"]
PathMode = Literal["rest", "pass"]


#: :attr:`Reference.packed`'s layout: position, velocity, acceleration, jerk, snap (ENU), yaw and its rates.
PACKED_POS, PACKED_VEL, PACKED_ACC, PACKED_JERK, PACKED_SNAP, PACKED_PSI, PACKED_PSI_DOT, PACKED_PSI_DDOT, PACKED_LEN = (
    0, 3, 6, 9, 12, 15, 16, 17, 18)


@dataclass(frozen=True, repr=False)
class Reference:
    """Reference state at one instant.

    Attributes
    ----------
    t : float
        Evaluation time [s].
    pos, vel, acc, jerk, snap : numpy.ndarray
        Position [m] and its first four time derivatives, shape (3,), ENU.
        The arrays are read-only.
    psi : float
        Yaw [rad], ENU convention (about +z from +x), unwrapped: it is
        continuous in time (except in ``step`` yaw mode) and may leave
        ``(-pi, pi]``.
    psi_dot, psi_ddot : float
        Yaw rate [rad/s] and yaw acceleration [rad/s²].
    segment : int
        Index of the current leg (leg ``k`` goes from waypoint ``k`` to
        ``k + 1``; a hold at waypoint ``k`` counts as part of leg ``k``, the
        hold at the last waypoint as part of the last leg). 0 before the start.
    done : bool
        True once the final waypoint is reached and every hold is over; the
        reference then stays at the final point.
    packed : numpy.ndarray
        All of it in one read-only array (``PACKED_*`` layout, what the
        compiled laws take): ``pos`` ... ``snap`` are views of it and ``psi``
        ... ``psi_ddot`` its values, read from it.
    """

    __slots__ = ("t", "packed", "segment", "done")      # by hand: dataclass's slots=True breaks frozen properties

    t: float
    packed: np.ndarray
    segment: int
    done: bool

    pos = property(lambda self: self.packed[_POS], doc="Position [m], ENU (read-only view of ``packed``).")
    vel = property(lambda self: self.packed[_VEL], doc="Velocity [m/s], ENU.")
    acc = property(lambda self: self.packed[_ACC], doc="Acceleration [m/s²], ENU.")
    jerk = property(lambda self: self.packed[_JERK], doc="Jerk [m/s³], ENU.")
    snap = property(lambda self: self.packed[_SNAP], doc="Snap [m/s⁴], ENU.")
    psi = property(lambda self: self.packed.item(PACKED_PSI), doc="Yaw [rad], ENU, unwrapped.")
    psi_dot = property(lambda self: self.packed.item(PACKED_PSI_DOT), doc="Yaw rate [rad/s].")
    psi_ddot = property(lambda self: self.packed.item(PACKED_PSI_DDOT), doc="Yaw acceleration [rad/s²].")

    def __repr__(self) -> str:
        return (f"Reference(t={self.t!r}, pos={self.pos.tolist()}, vel={self.vel.tolist()}, acc={self.acc.tolist()}, "
                f"psi={self.psi!r}, segment={self.segment!r}, done={self.done!r})")


#: :attr:`Reference.packed` 's vectors (slice objects made once: a slice written out is built on every use).
_POS, _VEL, _ACC, _JERK, _SNAP = (slice(at, at + 3) for at in (PACKED_POS, PACKED_VEL, PACKED_ACC, PACKED_JERK,
                                                                PACKED_SNAP))

_SET_T, _SET_PACKED, _SET_SEGMENT, _SET_DONE = (Reference.__dict__[f].__set__ for f in Reference.__slots__)


def _new_reference(t: float, packed: np.ndarray, segment: int, done: bool) -> Reference:
    """``Reference(t, packed, segment, done)`` without the frozen ``__init__`` 's ``object.__setattr__`` per field:
    the slots set directly."""
    ref = object.__new__(Reference)
    _SET_T(ref, t)
    _SET_PACKED(ref, packed)
    _SET_SEGMENT(ref, segment)
    _SET_DONE(ref, done)
    return ref


# ----------------------------------------------------------------------------
# Validation helpers
# ----------------------------------------------------------------------------


def _finite_scalar(value, name: str, *, positive: bool = False,
                   nonnegative: bool = False) -> float:
    """Return ``value`` as a finite float or raise ValueError."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {x}")
    if positive and x <= 0.0:
        raise ValueError(f"{name} must be > 0, got {x}")
    if nonnegative and x < 0.0:
        raise ValueError(f"{name} must be >= 0, got {x}")
    return x


def _per_item(value, n: int, name: str, *, positive: bool = False,
              nonnegative: bool = False) -> np.ndarray:
    """Broadcast a scalar or check a length-``n`` sequence of finite floats."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    elif arr.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have {n} entries, "
                         f"got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    if positive and np.any(arr <= 0.0):
        raise ValueError(f"{name} must be > 0, got {arr.tolist()}")
    if nonnegative and np.any(arr < 0.0):
        raise ValueError(f"{name} must be >= 0, got {arr.tolist()}")
    return arr


def _as_waypoints(waypoints) -> np.ndarray:
    """Check and return the waypoints as an (n, 3) float array, n >= 1."""
    try:
        wp = np.array(waypoints, dtype=float)
    except (TypeError, ValueError):
        raise ValueError("waypoints must be a sequence of 3-D points") from None
    if wp.ndim == 1 and wp.shape[0] == 3:
        wp = wp.reshape(1, 3)
    if wp.ndim != 2 or wp.shape[1] != 3:
        raise ValueError(f"waypoints must have shape (n, 3), got {wp.shape}")
    if wp.shape[0] < 1:
        raise ValueError("at least 1 waypoint is required, got 0")
    if not np.all(np.isfinite(wp)):
        raise ValueError("waypoints must be finite (no NaN or inf)")
    return wp


# ----------------------------------------------------------------------------
# Polynomial pieces
# ----------------------------------------------------------------------------


def _derivative_table(coef: np.ndarray, duration: float) -> np.ndarray:
    """Time-derivative coefficients of one piece.

    Parameters
    ----------
    coef : numpy.ndarray
        Shape (3, _NCOEF), ascending powers of s = (t - t0) / duration.
    duration : float
        Piece duration [s].

    Returns
    -------
    numpy.ndarray
        Shape (_NDER, 3, _NCOEF); entry [k] holds the coefficients, in powers
        of s, of the k-th derivative with respect to t.
    """
    table = np.zeros((_NDER, 3, _NCOEF))
    c = coef.copy()
    for k in range(_NDER):
        table[k] = c / duration**k
        # d/ds of sum c_j s^j.
        c = np.concatenate([c[:, 1:] * _EXPS[1:], np.zeros((3, 1))], axis=1)
    return table


def _blend(p0: np.ndarray, p1: np.ndarray, profile: np.ndarray) -> np.ndarray:
    """Coefficients (3, _NCOEF) of p0 + (p1 - p0) * profile(s)."""
    coef = np.outer(p1 - p0, profile)
    coef[:, 0] += p0
    return coef


def _constant(p: np.ndarray) -> np.ndarray:
    """Coefficients (3, _NCOEF) of a constant point."""
    coef = np.zeros((3, _NCOEF))
    coef[:, 0] = p
    return coef


def _spline_run(points: np.ndarray, durations: np.ndarray, r: int) -> list[np.ndarray]:
    """Minimum-derivative spline through ``points``, at rest at both ends.

    Parameters
    ----------
    points : numpy.ndarray
        Shape (m + 1, 3), the waypoints of the run.
    durations : numpy.ndarray
        Shape (m,), duration of each leg [s].
    r : int
        Minimised derivative (3 = jerk, 4 = snap). Each leg is a polynomial of
        degree 2r - 1, derivatives 1..r-1 vanish at both ends and derivatives
        1..2r-2 are continuous at interior waypoints.

    Returns
    -------
    list of numpy.ndarray
        Coefficients (3, _NCOEF) of each leg in normalised time.
    """
    m = len(durations)
    nc = 2 * r
    n = nc * m
    j = np.arange(nc, dtype=float)
    # d^k/ds^k s^j at s = 1 is j!/(j-k)!; at s = 0 it is k! for j == k.
    falling = np.ones((nc, nc))
    for k in range(1, nc):
        falling[k] = falling[k - 1] * np.maximum(j - (k - 1), 0.0)
    at_zero = np.diag([math.factorial(k) for k in range(nc)]).astype(float)

    A = np.zeros((n, n))
    b = np.zeros((n, 3))
    row = 0
    # Start: position, then derivatives 1..r-1 equal to zero.
    for k in range(r):
        A[row, 0:nc] = at_zero[k]
        if k == 0:
            b[row] = points[0]
        row += 1
    # Interior knots: both positions fixed, derivatives 1..2r-2 continuous.
    for i in range(1, m):
        left, right = (i - 1) * nc, i * nc
        A[row, left:left + nc] = falling[0]
        b[row] = points[i]
        row += 1
        A[row, right:right + nc] = at_zero[0]
        b[row] = points[i]
        row += 1
        ratio = durations[i] / durations[i - 1]
        for k in range(1, 2 * r - 1):
            # Scaled by T_i^k so the rows stay O(1).
            A[row, left:left + nc] = falling[k] * ratio**k
            A[row, right:right + nc] = -at_zero[k]
            row += 1
    # End: position, then derivatives 1..r-1 equal to zero.
    last = (m - 1) * nc
    for k in range(r):
        A[row, last:last + nc] = falling[k]
        if k == 0:
            b[row] = points[m]
        row += 1
    x = np.linalg.solve(A, b)
    out = []
    for i in range(m):
        coef = np.zeros((3, _NCOEF))
        coef[:, :nc] = x[i * nc:(i + 1) * nc].T
        out.append(coef)
    return out


def _septic_profile(s: float) -> tuple[float, float, float]:
    """Septic smoothstep and its first two derivatives with respect to s."""
    u = 1.0 - s
    value = s**4 * (35.0 + s * (-84.0 + s * (70.0 - 20.0 * s)))
    first = 140.0 * (s * u) ** 3
    second = 420.0 * (s * u) ** 2 * (u - s)
    return value, first, second


@kernel
def _leg_point(D, starts, inv, exps, t, psi, psi_dot, psi_ddot, out):
    """The leg of time ``t`` (``starts[i] <= t``, the last such; ``t`` inside the trajectory) and its point, into
    ``out`` (``PACKED_*`` layout, the yaw given): position and its derivatives ``D[i] @ s**exps`` at the leg's
    normalised time s, each derivative's 3 rows one ``np.dot`` (BLAS, as numpy's stacked matmul). Returns i."""
    i = np.searchsorted(starts, t, side="right") - 1
    s = (t - starts[i]) * inv[i]
    powers = np.empty(exps.size)
    for k in range(exps.size):
        powers[k] = s ** exps[k]
    for d in range(D.shape[1]):
        out[3 * d:3 * d + 3] = np.dot(D[i, d], powers)
    out[PACKED_PSI] = psi
    out[PACKED_PSI_DOT] = psi_dot
    out[PACKED_PSI_DDOT] = psi_ddot
    return i


#: _leg_point at Trajectory.evaluate's one call site: the trajectory's own arrays, float times and yaws, a new vector
_leg_point_at = entry_on_first_call(_leg_point, globals(), "_leg_point_at")


# ----------------------------------------------------------------------------
# Trajectory
# ----------------------------------------------------------------------------


class Trajectory:
    """Piecewise-polynomial position and yaw reference through waypoints.

    Parameters
    ----------
    waypoints : array_like
        Shape (n, 3), ENU points [m], n >= 1. A single point gives a hover
        reference.
    durations : float or array_like, optional
        Duration of each of the n - 1 legs [s], all > 0. Exclusive with
        ``speed``.
    speed : float, optional
        Cruise speed [m/s] > 0: each leg lasts ``max(distance / speed,
        min_duration)`` where distance is the 3-D leg length. This is the
        *average* speed of a leg; in rest-to-rest mode the peak speed is
        35/16 (septic) or 15/8 (quintic) times larger.
    min_duration : float, optional
        Lower bound on leg duration when ``speed`` is used [s], > 0.
    hold : float or array_like, optional
        Time spent at rest at each waypoint [s], >= 0, scalar or n values.
        ``hold[0]`` delays the departure, ``hold[-1]`` delays ``done``.
    start_time : float, optional
        Time at which the trajectory begins [s]; the first waypoint is left
        at ``start_time + hold[0]`` and held at any earlier time.
    order : {"snap", "jerk"}, optional
        Minimum-snap (degree 7) or minimum-jerk (degree 5) legs.
    mode : {"rest", "pass"}, optional
        ``"rest"``: stop at every waypoint (rest-to-rest legs, zero velocity,
        acceleration and jerk at each waypoint). ``"pass"``: one global
        spline passing through the waypoints with continuous velocity; the
        vehicle only stops at the ends and at waypoints with a hold time.
    yaw : {"fixed", "along_path", "step"}, optional
        ``"fixed"``: psi = ``psi0`` throughout. ``"along_path"``: psi is the
        heading of the current leg (direction of horizontal travel, chord
        from waypoint to waypoint); at a waypoint the yaw turns from the
        incoming to the outgoing heading the short way round (an exact
        reversal turns by -pi) with a septic
        profile lasting ``turn_time`` and centred on the waypoint's stop
        (on the pass time in ``"pass"`` mode, where the tangent turns
        continuously, so the yaw is then a smooth approximation of the
        velocity direction). ``"step"``: as ``along_path`` but psi jumps by
        the heading change at the centre of each stop; psi is then
        discontinuous and its derivatives are reported as zero.
    psi0 : float, optional
        Yaw of ``fixed`` mode [rad]. In the other modes, the initial heading
        is unwrapped to lie within pi of ``psi0``, and legs with no
        horizontal motion before the first horizontal leg use ``psi0``
        (later ones keep the previous heading).
    turn_time : float, optional
        Duration of a yaw turn in ``along_path`` mode [s], > 0. It is
        shortened where needed so that turns never overlap and stay inside
        ``[start_time, end_time]``.

    Raises
    ------
    ValueError
        On empty or non-finite waypoints, non-positive durations or speed,
        missing or conflicting timing arguments, negative holds or an
        unknown mode.
    """

    def __init__(self, waypoints, *, durations=None, speed=None,
                 min_duration: float = 0.5, hold=0.0, start_time: float = 0.0,
                 order: PathOrder = "snap", mode: PathMode = "rest",
                 yaw: YawMode = "fixed", psi0: float = 0.0,
                 turn_time: float = 2.0) -> None:
        wp = _as_waypoints(waypoints)
        n = wp.shape[0]
        if order not in ("snap", "jerk"):
            raise ValueError(f"order must be 'snap' or 'jerk', got {order!r}")
        if mode not in ("rest", "pass"):
            raise ValueError(f"mode must be 'rest' or 'pass', got {mode!r}")
        t0 = _finite_scalar(start_time, "start_time")
        holds = _per_item(hold, n, "hold", nonnegative=True)
        legs = self._leg_durations(wp, durations, speed, min_duration)

        # Pieces: hold[0], leg 0, hold[1], leg 1, ..., hold[n-1].
        if mode == "rest" or n < 3:
            profile = _SEPTIC if order == "snap" else _QUINTIC
            leg_coefs = [_blend(wp[i], wp[i + 1], profile) for i in range(n - 1)]
        else:
            leg_coefs = self._pass_coefs(wp, legs, holds, 4 if order == "snap" else 3)

        starts, coefs, durs, segs = [], [], [], []
        arrive, depart = np.zeros(n), np.zeros(n)
        t = t0
        for i in range(n):
            arrive[i] = t
            if holds[i] > 0.0:
                starts.append(t)
                coefs.append(_constant(wp[i]))
                durs.append(holds[i])
                segs.append(min(i, max(n - 2, 0)))
                t += holds[i]
            depart[i] = t
            if i < n - 1:
                starts.append(t)
                coefs.append(leg_coefs[i])
                durs.append(legs[i])
                segs.append(i)
                t += legs[i]
        self._setup(wp, legs, arrive, depart, starts, coefs, durs, segs,
                    t_begin=t0, t_end=t)
        self._setup_yaw(yaw, psi0, turn_time)

    # -- construction helpers ------------------------------------------------

    @staticmethod
    def _leg_durations(wp: np.ndarray, durations, speed, min_duration) -> np.ndarray:
        """Leg durations from explicit values or from a cruise speed."""
        m = wp.shape[0] - 1
        if durations is not None and speed is not None:
            raise ValueError("give either durations or speed, not both")
        if m == 0:
            if speed is not None:
                _finite_scalar(speed, "speed", positive=True)
            return np.zeros(0)
        if durations is not None:
            return _per_item(durations, m, "durations", positive=True)
        if speed is None:
            raise ValueError("durations or speed is required with 2 or more waypoints")
        v = _finite_scalar(speed, "speed", positive=True)
        t_min = _finite_scalar(min_duration, "min_duration", positive=True)
        dist = np.linalg.norm(np.diff(wp, axis=0), axis=1)
        return np.maximum(dist / v, t_min)

    @staticmethod
    def _pass_coefs(wp: np.ndarray, legs: np.ndarray, holds: np.ndarray,
                    r: int) -> list[np.ndarray]:
        """Spline legs, split into runs at waypoints that have a hold."""
        n = wp.shape[0]
        stops = [0] + [i for i in range(1, n - 1) if holds[i] > 0.0] + [n - 1]
        coefs: list[np.ndarray] = []
        for a, b in zip(stops[:-1], stops[1:]):
            coefs.extend(_spline_run(wp[a:b + 1], legs[a:b], r))
        return coefs

    @classmethod
    def _from_pieces(cls, waypoints: np.ndarray, coefs: Sequence[np.ndarray],
                     durations: Sequence[float], start_time: float,
                     yaw: YawMode, psi0: float, turn_time: float) -> "Trajectory":
        """Build from explicit pieces, one per leg between the waypoints."""
        self = cls.__new__(cls)
        durs = [float(d) for d in durations]
        starts = list(start_time + np.concatenate([[0.0], np.cumsum(durs)[:-1]]))
        times = np.concatenate([[start_time], start_time + np.cumsum(durs)])
        self._setup(np.asarray(waypoints, float), np.asarray(durs), times, times,
                    starts, list(coefs), durs, list(range(len(durs))),
                    t_begin=start_time, t_end=float(times[-1]))
        self._setup_yaw(yaw, psi0, turn_time)
        return self

    def _setup(self, wp, legs, arrive, depart, starts, coefs, durs, segs, *,
               t_begin: float, t_end: float) -> None:
        """Store the waypoint timing and precompute the derivative tables."""
        self._wp = wp
        self._legs = np.asarray(legs, float)
        self._arrive = np.asarray(arrive, float)
        self._depart = np.asarray(depart, float)
        self._t_begin = float(t_begin)
        self._t_end = float(t_end)
        self._starts = np.array(starts, dtype=float)
        self._segs = list(segs)
        self._inv = np.array([1.0 / d for d in durs], dtype=float)
        if coefs:
            self._D = np.stack([_derivative_table(c, d) for c, d in zip(coefs, durs)])
        else:
            self._D = np.zeros((0, _NDER, 3, _NCOEF))
        # Rest states held before the start and after the end.
        first = np.zeros((_NDER, 3))
        first[0] = wp[0]
        last = np.zeros((_NDER, 3))
        last[0] = wp[-1]
        first.flags.writeable = False
        last.flags.writeable = False
        self._first, self._last = first, last
        self._last_seg = max(len(wp) - 2, 0)

    def _setup_yaw(self, yaw: YawMode, psi0: float, turn_time: float) -> None:
        """Build the yaw schedule: a list of turns at the waypoints."""
        if yaw not in ("fixed", "along_path", "step"):
            raise ValueError(f"yaw must be 'fixed', 'along_path' or 'step', got {yaw!r}")
        psi0 = _finite_scalar(psi0, "psi0")
        turn_time = _finite_scalar(turn_time, "turn_time", positive=True)
        self._turn_start: list[float] = []
        self._turns: list[tuple[float, float, float, float]] = []
        self._psi_init = psi0
        if yaw == "fixed":
            return

        # Heading of each leg, inherited when the leg has no horizontal motion.
        headings = []
        prev = None
        for d in np.diff(self._wp, axis=0):
            if math.hypot(d[0], d[1]) > _HEADING_EPS:
                h = math.atan2(d[1], d[0])
                ref = psi0 if prev is None else prev
                prev = ref + wrap_angle(h - ref)
            headings.append(psi0 if prev is None else prev)
        if not headings:
            return
        self._psi_init = headings[0]

        # Turns at interior waypoints, centred on the middle of the stop.
        corners = [(float(0.5 * (self._arrive[k] + self._depart[k])),     # floats: _yaw's bisection compares them
                    headings[k] - headings[k - 1])
                   for k in range(1, len(headings))
                   if abs(headings[k] - headings[k - 1]) > 1e-12]
        psi = headings[0]
        for idx, (c, delta) in enumerate(corners):
            if yaw == "step":
                width = 0.0
            else:
                gaps = [turn_time, 2.0 * (c - self._t_begin), 2.0 * (self._t_end - c)]
                if idx > 0:
                    gaps.append(c - corners[idx - 1][0])
                if idx + 1 < len(corners):
                    gaps.append(corners[idx + 1][0] - c)
                width = min(gaps)
            begin = c - 0.5 * width
            self._turn_start.append(begin)
            self._turns.append((begin, width, delta, psi))
            psi += delta

    # -- public API ------------------------------------------------------------

    @property
    def waypoints(self) -> np.ndarray:
        """Waypoints, shape (n, 3) [m] (a copy)."""
        return self._wp.copy()

    @property
    def durations(self) -> np.ndarray:
        """Duration of each leg, shape (n - 1,) [s] (holds excluded)."""
        return self._legs.copy()

    @property
    def arrival_times(self) -> np.ndarray:
        """Time at which each waypoint is reached, shape (n,) [s]."""
        return self._arrive.copy()

    @property
    def departure_times(self) -> np.ndarray:
        """Time at which each waypoint is left (after its hold), shape (n,) [s]."""
        return self._depart.copy()

    @property
    def start_time(self) -> float:
        """Time at which the trajectory begins [s]."""
        return self._t_begin

    @property
    def end_time(self) -> float:
        """Time after which the reference is done [s]."""
        return self._t_end

    @property
    def n_segments(self) -> int:
        """Number of legs (n - 1)."""
        return len(self._wp) - 1

    def evaluate(self, t: float) -> Reference:
        """Evaluate the reference at time ``t``.

        Parameters
        ----------
        t : float
            Time [s]. Before the start the first waypoint is held; from
            ``end_time`` on the last waypoint is held with ``done = True``.

        Returns
        -------
        Reference
            Position, derivatives, yaw and progress at ``t``.

        Raises
        ------
        ValueError
            If ``t`` is NaN.
        """
        t = float(t)
        if t != t:
            raise ValueError("evaluation time t must not be NaN")
        done = t >= self._t_end
        psi, psi_dot, psi_ddot = self._yaw(t)
        packed = np.empty(PACKED_LEN)
        if done or t <= self._t_begin:
            held, seg = (self._last, self._last_seg) if done else (self._first, 0)
            packed[:PACKED_PSI] = held.reshape(PACKED_PSI)
            packed[PACKED_PSI], packed[PACKED_PSI_DOT], packed[PACKED_PSI_DDOT] = psi, psi_dot, psi_ddot
        else:
            seg = self._segs[_leg_point_at(self._D, self._starts, self._inv, _EXPS, t, psi, psi_dot, psi_ddot,
                                           packed)]
        packed.setflags(False)                 # write=False, positional: cheaper than by keyword or .flags
        return _new_reference(t, packed, seg, done)

    __call__ = evaluate

    def _yaw(self, t: float) -> tuple[float, float, float]:
        """Yaw, rate and acceleration at ``t``."""
        j = bisect_right(self._turn_start, t) - 1
        if j < 0:
            return self._psi_init, 0.0, 0.0
        begin, width, delta, base = self._turns[j]
        if t >= begin + width:
            return base + delta, 0.0, 0.0
        inv = 1.0 / width
        value, first, second = _septic_profile((t - begin) * inv)
        return base + delta * value, delta * first * inv, delta * second * inv * inv


# ----------------------------------------------------------------------------
# Scenario helpers
# ----------------------------------------------------------------------------


def from_waypoints(waypoints, **kwargs) -> Trajectory:
    """Build a :class:`Trajectory` through ``waypoints``.

    Parameters
    ----------
    waypoints : array_like
        Shape (n, 3), ENU points [m].
    **kwargs
        Keyword arguments of :class:`Trajectory` (``durations`` or ``speed``,
        ``hold``, ``start_time``, ``order``, ``mode``, ``yaw``, ``psi0``,
        ``turn_time``, ``min_duration``).

    Returns
    -------
    Trajectory
    """
    return Trajectory(waypoints, **kwargs)


def square_path(side: float = 2.5, segment_time: float = 5.0,
                altitude: float = 1.0, *, origin=(0.0, 0.0),
                clockwise: bool = False, yaw: YawMode = "along_path",
                turn_time: float = 2.0, order: PathOrder = "snap",
                hold: float = 0.0, start_time: float = 0.0) -> Trajectory:
    """Closed square of the thesis, section 4.4.1.

    Starts at ``origin`` and runs +x first, then +y (-y when ``clockwise``),
    returning to the origin; each side is a rest-to-rest leg of
    ``segment_time``. With the defaults the corners are reached at
    t = 5, 10, 15, 20 s and ``yaw="along_path"`` keeps psi along the side
    being flown (0, pi/2, pi, 3pi/2 counter-clockwise). ``yaw="step"`` gives
    the ``square-step`` scenario (psi jumps 90° at each corner).

    Parameters
    ----------
    side : float
        Side length [m], > 0.
    segment_time : float
        Time per side [s], > 0.
    altitude : float
        Constant ENU height z [m].
    origin : sequence of float
        Horizontal start point (x, y) [m].
    clockwise : bool
        Direction of travel seen from above.
    yaw, turn_time, order, hold, start_time
        As in :class:`Trajectory`.

    Returns
    -------
    Trajectory
    """
    side = _finite_scalar(side, "side", positive=True)
    z = _finite_scalar(altitude, "altitude")
    ox, oy = (_finite_scalar(v, "origin") for v in origin)
    sy = -side if clockwise else side
    pts = [(ox, oy, z), (ox + side, oy, z), (ox + side, oy + sy, z),
           (ox, oy + sy, z), (ox, oy, z)]
    return Trajectory(pts, durations=segment_time, hold=hold,
                      start_time=start_time, order=order, yaw=yaw,
                      turn_time=turn_time)


def line_path(velocity=(0.05, 0.05, 0.05), duration: float = 60.0, *,
              start=(0.0, 0.0, 0.0), ramp_time: float = 2.0,
              start_time: float = 0.0, yaw: YawMode = "fixed",
              psi0: float = 0.0) -> Trajectory:
    """Constant-velocity straight line of the thesis, section 4.4.3.

    The thesis commands ẋ = ẏ = ż = 5 cm/s with psi = 0 for the inverted
    pendulum. A velocity step would demand an infinite acceleration, so the
    velocity ramps from rest to ``velocity`` with a septic smoothstep during
    ``ramp_time`` (acceleration, jerk and snap are zero at both ends of the
    ramp, position is C⁴), stays exactly constant, and ramps back to rest
    over the last ``ramp_time`` of ``duration``; the end point is then held.
    Each ramp covers ``velocity * ramp_time / 2``, so the total displacement
    is ``velocity * (duration - ramp_time)``.

    Parameters
    ----------
    velocity : sequence of float
        Cruise velocity (vx, vy, vz), ENU [m/s], not all zero.
    duration : float
        Total motion time, ramps included [s], >= 2 * ramp_time.
    start : sequence of float
        Start point [m].
    ramp_time : float
        Duration of each ramp [s], > 0.
    start_time : float
        Time at which the ramp-up begins [s].
    yaw : {"fixed", "along_path"}
        ``fixed`` holds ``psi0``; ``along_path`` faces the horizontal
        direction of travel.
    psi0 : float
        Yaw of ``fixed`` mode [rad].

    Returns
    -------
    Trajectory
        Legs: 0 ramp-up, 1 cruise, 2 ramp-down (segment index).

    Raises
    ------
    ValueError
        On non-finite inputs, zero velocity, non-positive times or a
        duration shorter than two ramps.
    """
    v = np.asarray(velocity, dtype=float)
    p0 = np.asarray(start, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"velocity must be 3 finite values, got {velocity!r}")
    if p0.shape != (3,) or not np.all(np.isfinite(p0)):
        raise ValueError(f"start must be 3 finite values, got {start!r}")
    if not np.any(v):
        raise ValueError("velocity must not be zero")
    if yaw == "step":
        raise ValueError("yaw='step' has no corner to step at on a straight line")
    total = _finite_scalar(duration, "duration", positive=True)
    ramp = _finite_scalar(ramp_time, "ramp_time", positive=True)
    t0 = _finite_scalar(start_time, "start_time")
    cruise = total - 2.0 * ramp
    if cruise < 0.0:
        raise ValueError(f"duration ({total} s) must be at least 2 * ramp_time "
                         f"({2.0 * ramp} s)")
    pts, coefs, durs = _line_pieces(p0, v, cruise, ramp)
    return Trajectory._from_pieces(np.array(pts), coefs, durs, t0, yaw, psi0, 1.0)


def _line_pieces(p0: np.ndarray, v: np.ndarray, cruise: float, ramp: float):
    """Waypoints, polynomial pieces and durations of a septic ramp-up, a cruise at ``v`` and a ramp-down."""
    p1 = p0 + 0.5 * ramp * v
    p2 = p1 + cruise * v
    p3 = p2 + 0.5 * ramp * v
    linear = np.zeros(_NCOEF)
    linear[1] = 1.0
    coefs = [np.outer(ramp * v, _SEPTIC_INT), np.outer(cruise * v, linear),
             np.outer(ramp * v, linear - _SEPTIC_INT)]
    for c, p in zip(coefs, (p0, p1, p2)):
        c[:, 0] += p
    if cruise == 0.0:
        # Ramp up then straight back down.
        return [p0, p1, p3], [coefs[0], coefs[2]], [ramp, ramp]
    return [p0, p1, p2, p3], coefs, [ramp, cruise, ramp]


def vertical_line(start, z_end: float, rate: float, *, ramp_time: float = 0.5, start_time: float = 0.0,
                  psi0: float = 0.0) -> Trajectory:
    """A vertical leg from ``start`` to height ``z_end`` at ``rate``, with septic speed ramps at both ends.

    The take-off climb and the landing descent of the flight cycle. A leg too short
    for its two ramps is flown rest-to-rest as one minimum-snap piece at the same
    mean speed instead.

    Parameters
    ----------
    start : sequence of float
        ENU start point, m.
    z_end : float
        Height (ENU z, m) where the leg ends, at rest.
    rate : float
        Cruise vertical speed, m/s, > 0 (the sign follows ``z_end - start[2]``).
    ramp_time : float
        Duration of each speed ramp, s, > 0.
    start_time : float
        Time of the start, s.
    psi0 : float
        Yaw held throughout, rad.

    Examples
    --------
    >>> leg = vertical_line([0.0, 0.0, 0.15], 2.0, 0.5, start_time=1.0)
    >>> round(leg.end_time, 3), round(float(leg.evaluate(leg.end_time).pos[2]), 3)
    (5.2, 2.0)
    >>> round(float(leg.evaluate(2.5).vel[2]), 3)
    0.5
    """
    p0 = np.asarray(start, dtype=float).copy()
    ramp = _finite_scalar(ramp_time, "ramp_time", positive=True)
    speed = _finite_scalar(rate, "rate", positive=True)
    dz = _finite_scalar(z_end, "z_end") - p0[2]
    t0 = _finite_scalar(start_time, "start_time")
    p1 = p0.copy()
    p1[2] = float(z_end)
    if abs(dz) < 1e-9:
        return from_waypoints([p0], yaw="fixed", psi0=psi0, start_time=t0)
    cruise = abs(dz) / speed - ramp
    if cruise <= 0.0:
        return from_waypoints([p0, p1], speed=speed, yaw="fixed", psi0=psi0, start_time=t0, min_duration=0.2)
    pts, coefs, durs = _line_pieces(p0, np.array([0.0, 0.0, np.sign(dz) * speed]), cruise, ramp)
    return Trajectory._from_pieces(np.array(pts), coefs, durs, t0, "fixed", psi0, 1.0)


def vertical_cycle(start, *, height: float, hold: float = 2.0, climb_rate: float = 0.5, hover: float = 10.0,
                   descent_rate: float = 0.3, land_depth: float = 0.05, ramp_time: float = 0.5,
                   psi0: float = 0.0) -> Trajectory:
    """Hold on the ground, climb to ``height``, hover, descend to the ground: the ground cycle of a landed start.

    The climb and the descent are constant-rate lines with septic ramps
    (:func:`line_path`); the descent ends ``land_depth`` below the start so the
    gear is pressed onto the ground rather than hovering on it.

    Parameters
    ----------
    start : sequence of float
        The landed position (ENU, m).
    height : float
        Altitude of the hover (z, m), above ``start``.
    hold, hover : float
        Seconds on the ground before the climb, and at ``height``.
    climb_rate, descent_rate : float
        Cruise vertical speeds (m/s), > 0.
    land_depth : float
        How far below ``start`` the descent's end lies (m), >= 0.
    ramp_time : float
        Duration of each speed ramp (s), > 0.
    psi0 : float
        Yaw held throughout (rad).

    Raises
    ------
    ValueError
        On a height not above the start, a negative depth, non-positive rates or times.
    """
    p0 = np.asarray(start, dtype=float)
    ramp = _finite_scalar(ramp_time, "ramp_time", positive=True)
    up = _finite_scalar(height, "height") - p0[2]
    down = up + _finite_scalar(land_depth, "land_depth")
    if up <= 0.0 or land_depth < 0.0:
        raise ValueError(f"height ({height}) must be above the start ({p0[2]:.3f}) and land_depth >= 0")
    rate_up = _finite_scalar(climb_rate, "climb_rate", positive=True)
    rate_down = _finite_scalar(descent_rate, "descent_rate", positive=True)
    pts, coefs, durs = [p0], [_constant(p0)], [_finite_scalar(hold, "hold", positive=True)]
    for dz, rate, wait in ((up, rate_up, hover), (-down, -rate_down, None)):
        v = np.array([0.0, 0.0, rate])
        cruise = dz / rate - ramp
        if cruise < 0.0:
            raise ValueError(f"a {abs(dz):.2f} m leg at {abs(rate)} m/s is shorter than its ramps ({ramp} s)")
        lp, lc, ld = _line_pieces(pts[-1], v, cruise, ramp)
        pts += lp[1:]
        coefs += lc
        durs += ld
        if wait is not None:
            coefs.append(_constant(pts[-1]))
            durs.append(_finite_scalar(wait, "hover", positive=True))
            pts.append(pts[-1])
    return Trajectory._from_pieces(np.array(pts), coefs, durs, 0.0, "fixed", psi0, 1.0)
