"""What a flight looks like: the world geometry of the vehicle, its rotors, the cable and the load, per log row.

Pure numpy, shared by the Rerun view (:mod:`flightview.rerun_view`) and the
matplotlib animation (:mod:`flightview.animate`), so both draw the same thing.

Frames as in the model: world ENU (z up), body FLU, R_IB = Rz(psi) Ry(theta)
Rx(phi) (A.7); rotor frames R_BC2 = Rx(-beta) Ry(alpha_R) (2.53) and R_BC3 =
Rx(+beta) Ry(alpha_L) (2.54), each rotor's thrust along its frame's z; the
load at d4^B = Ry(gamma_2) Rx(gamma_1) [0, 0, -l] from the body origin (2.1).

The cable
---------
The model's cable is a massless rigid rod, always taut. A log may say
otherwise: if the :class:`~flightlog.log.FlightLog` carries an attribute
``tension`` (N, one value per row) or ``slack`` (bool per row), rows with
``tension <= 0`` or ``slack`` true are drawn slack: a sagging polyline of
:data:`CABLE_POINTS` points whose length is ``l`` (:func:`cable_polyline`),
in :data:`SLACK_RGB` instead of :data:`TAUT_RGB`. Today's readers
(:func:`flightlog.log.read_csv` refuses unknown columns) produce neither, so
every row of a file is taut until the log format gains such a column.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dynamics.kinematics import load_offset, rotation_body_to_world, rotation_rotor_left, rotation_rotor_right

__all__ = ["Scene", "build_scene", "body_box", "cable_polyline", "cable_slack", "THRUST_SCALE_M_PER_N",
           "ROTOR_RADIUS_M", "CABLE_POINTS", "TAUT_RGB", "SLACK_RGB"]

#: Length of a thrust arrow per newton of rotor thrust (hover, ~8 N, draws 0.32 m).
THRUST_SCALE_M_PER_N = 0.04
#: Radius of the drawn rotor disc, m (a 10-inch propeller).
ROTOR_RADIUS_M = 0.127
#: Points of a drawn cable (2 when taut: a straight segment).
CABLE_POINTS = 16
TAUT_RGB = (230, 230, 230)
SLACK_RGB = (255, 140, 0)


def body_box(params) -> tuple[np.ndarray, np.ndarray]:
    """The main body drawn as a box in B: centre d1, half-sizes from the rotor arms and d1 (Table 2.1).

    Half-length 0.35 d_y along x, half-width 0.2 d_y along y, half-height
    |d1_z| along z (d_y = |d2_y|, the rotor arm (2.58)): 95 x 54 x 46 mm
    half-sizes for the thesis vehicle.

    Returns
    -------
    centre, half_sizes : ndarray (3,)
        Body frame B, m.
    """
    dy = abs(params.d2[1])
    return np.asarray(params.d1, float), np.array([0.35 * dy, 0.2 * dy, max(abs(params.d1[2]), 0.02)])


def cable_slack(log) -> np.ndarray:
    """Per row, whether the cable is slack: from the SITL's ``taut`` column (``log.tether``), ``log.tension``
    (<= 0) or ``log.slack``; else all taut."""
    n = len(log.t)
    tether = getattr(log, "tether", None)
    if tether is not None:
        return ~(np.asarray(tether, float)[:, 1] > 0.5)
    tension = getattr(log, "tension", None)
    if tension is not None:
        tension = np.asarray(tension, float).reshape(-1)
        if tension.shape != (n,):
            raise ValueError(f"tension: expected {n} values, got {tension.shape[0]}")
        return ~(tension > 0.0)
    slack = getattr(log, "slack", None)
    if slack is not None:
        slack = np.asarray(slack, bool).reshape(-1)
        if slack.shape != (n,):
            raise ValueError(f"slack: expected {n} values, got {slack.shape[0]}")
        return slack
    return np.zeros(n, bool)


def cable_polyline(p0: np.ndarray, p1: np.ndarray, length: float, slack: bool, n: int = CABLE_POINTS) -> np.ndarray:
    """The cable from the attachment ``p0`` to the load ``p1`` (world, m).

    Taut: the straight segment (2 points). Slack: a parabola hanging below
    the chord (sag along world -z), deep enough that its arc length is
    ``length`` when the chord is shorter than the cable, sampled at ``n`` points.
    """
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    if not slack:
        return np.vstack([p0, p1])
    chord = float(np.linalg.norm(p1 - p0))
    s = np.linspace(0.0, 1.0, n)
    line = p0 + np.outer(s, p1 - p0)
    shape = 4.0 * s * (1.0 - s)                       # 0 at the ends, 1 mid-span
    if chord >= length or chord == 0.0:
        sag = 0.0 if chord else 0.5 * length
    else:
        sag = _parabola_sag(chord, length)
    return line - np.outer(shape * sag, [0.0, 0.0, 1.0])


def _parabola_sag(chord: float, length: float) -> float:
    """Sag h of the parabola 4 h s (1 - s) over ``chord`` whose arc length is ``length`` (bisection, 1e-9 m)."""
    s = np.linspace(0.0, 1.0, 257)
    dx = chord * np.diff(s)

    def arc(h: float) -> float:
        return float(np.sum(np.hypot(dx, np.diff(4.0 * h * s * (1.0 - s)))))
    lo, hi = 0.0, length
    while hi - lo > 1e-9:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if arc(mid) < length else (lo, mid)
    return 0.5 * (lo + hi)


@dataclass
class Scene:
    """World geometry of every row of a log (N rows, world ENU, m).

    Attributes
    ----------
    position : (N, 3)
        Body origin xi.
    R : (N, 3, 3)
        R_IB (A.7).
    rotor_pos : (N, 2, 3)
        Right and left rotor axes xi + R d2, xi + R d3.
    rotor_R : (N, 2, 3, 3)
        World orientation of the rotor frames, R_IB R_BC2 (2.53) and R_IB R_BC3 (2.54).
    thrust : (N, 2, 3)
        Thrust arrows, rotor z axis times f x :data:`THRUST_SCALE_M_PER_N`.
    load : (N, 3)
        Load position xi + R d4^B (2.1), (2.6).
    slack : (N,) bool
        Cable drawn slack (:func:`cable_slack`).
    finite : (N,) bool
        Rows whose pose is finite (a tlog has NaN where a stream had no data).
    """

    position: np.ndarray
    R: np.ndarray
    rotor_pos: np.ndarray
    rotor_R: np.ndarray
    thrust: np.ndarray
    load: np.ndarray
    slack: np.ndarray
    finite: np.ndarray
    params: object

    def cable(self, k: int) -> np.ndarray:
        """The cable polyline of row ``k`` (:func:`cable_polyline`)."""
        return cable_polyline(self.position[k], self.load[k], self.params.l, bool(self.slack[k]))


def build_scene(log, params) -> Scene:
    """The :class:`Scene` of a :class:`~flightlog.log.FlightLog` for the vehicle ``params`` (VehicleParams).

    Rows with a non-finite pose keep NaN geometry and ``finite`` False;
    missing tilt angles or load angles draw as 0 (vertical rotors, hanging load).
    """
    q = np.asarray(log.x[:, :10], float)
    n = q.shape[0]
    finite = np.all(np.isfinite(q[:, :6]), axis=1)
    R = np.full((n, 3, 3), np.nan)
    rotor_R = np.full((n, 2, 3, 3), np.nan)
    load = np.full((n, 3), np.nan)
    rotor_pos = np.full((n, 2, 3), np.nan)
    thrust = np.full((n, 2, 3), np.nan)
    f = np.nan_to_num(np.asarray(log.u[:, :2], float))
    d2, d3 = np.asarray(params.d2, float), np.asarray(params.d3, float)
    for k in np.flatnonzero(finite):
        phi, theta, psi, a_r, a_l, g1, g2 = np.nan_to_num(q[k, 3:10])
        Rk = rotation_body_to_world(phi, theta, psi)
        R[k] = Rk
        rotor_R[k, 0] = Rk @ rotation_rotor_right(a_r, params.beta)
        rotor_R[k, 1] = Rk @ rotation_rotor_left(a_l, params.beta)
        rotor_pos[k, 0] = q[k, :3] + Rk @ d2
        rotor_pos[k, 1] = q[k, :3] + Rk @ d3
        thrust[k] = rotor_R[k, :, :, 2] * (f[k, :, None] * THRUST_SCALE_M_PER_N)
        load[k] = q[k, :3] + Rk @ load_offset(g1, g2, params.l)
    tether = getattr(log, "tether", None)
    if tether is not None:                 # the SITL's load position: on the ground when the cable is slack
        logged = np.asarray(tether, float)[:, 2:5]
        ok = np.all(np.isfinite(logged), axis=1)
        load[ok] = logged[ok]
    return Scene(position=q[:, :3].copy(), R=R, rotor_pos=rotor_pos, rotor_R=rotor_R, thrust=thrust, load=load,
                 slack=cable_slack(log), finite=finite, params=params)
