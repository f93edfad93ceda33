"""Ground contact: a flat ground at home altitude (z = 0 ENU) under the gear points and the load.

Normal force: penalty spring-damper on the penetration depth, never pulling,

    F_n = max(0, k delta - c z_dot),    delta = -z > 0.

Tangential force: Coulomb friction by a stiction anchor (the elasto-plastic
"bristle" of Dahl / Drake's and MuJoCo's soft contacts): each touching point
has an anchor a on the ground; F_t = -k_t (p_xy - a) - c_t v_xy, capped at
mu_s F_n. Between substeps the anchor follows a sliding point so that the
spring carries mu_k F_n (kinetic friction), and stays put while the point
sticks, so a resting body does not creep (regularised Coulomb friction creeps
2.4-9.7 mm in 60 s at every stable step; the anchor rests with 0 drift).

Penalty rather than complementarity: the plant is an explicit fixed-step RK4,
a penalty contact keeps it so (no LCP per substep), and its stiffness is
checked against the RK4 stability region when the parameters are loaded
(:func:`stable_substep`); complementarity would give exact non-penetration at
the cost of an event per contact change and a solver per step.
"""

from __future__ import annotations

import math

import numpy as np

from .config import ParamError
from .kinematics import skew

GROUND_Z = 0.0           # m, home altitude in ENU


class ContactPoints:
    """Penalty contact with stiction anchors for a set of points (the gear's, or the load's one).

    Scalar code: with four gear points and one load point, numpy's per-call
    overhead would cost more than the arithmetic.

    Parameters
    ----------
    k, c : float
        Normal stiffness (N/m) and damping (N s/m) per point.
    k_t, c_t : float
        Tangential anchor stiffness (N/m) and damping (N s/m) per point.
    mu_s, mu_k : float
        Static and kinetic Coulomb coefficients.
    n : int
        Number of points.
    """

    def __init__(self, k: float, c: float, k_t: float, c_t: float, mu_s: float, mu_k: float, n: int):
        self.k, self.c, self.k_t, self.c_t = float(k), float(c), float(k_t), float(c_t)
        self.mu_s, self.mu_k = float(mu_s), float(mu_k)
        self.anchor: list[tuple[float, float] | None] = [None] * n    # None: not touching
        self.new_touchdowns: list[float] = []    # downward speeds of the touchdowns since take_touchdowns()

    @property
    def touching(self) -> bool:
        """Whether any point has an anchor (was touching at the end of the last substep)."""
        return self.anchor.count(None) != len(self.anchor)

    def force(self, i: int, px, py, pz, vx, vy, vz):
        """World force (fx, fy, fz) on point ``i`` at (px, py, pz) moving at (vx, vy, vz); None above the ground."""
        pen = GROUND_Z - pz
        if pen <= 0.0:
            return None
        fn = self.k * pen - self.c * vz
        if fn < 0.0:
            fn = 0.0
        a = self.anchor[i]
        if a is None:                      # touching within the substep: no spring yet, the damper only
            fx, fy = -self.c_t * vx, -self.c_t * vy
        else:
            fx = -self.k_t * (px - a[0]) - self.c_t * vx
            fy = -self.k_t * (py - a[1]) - self.c_t * vy
        norm = math.hypot(fx, fy)
        if norm > self.mu_s * fn:
            scale = self.mu_k * fn / norm
            fx, fy = fx * scale, fy * scale
        return fx, fy, fn

    def update_anchor(self, i: int, px, py, pz, vz, vz_before: float = 0.0) -> float:
        """End of a substep for point ``i``: anchor a new touch, drag a sliding anchor, drop a lifted point.

        A new touch records its touchdown speed: the larger downward speed of the
        point at the start (``vz_before``) and the end of the substep, within
        g h (0.1 m/s at 10 ms) of the speed at the instant of contact.
        Returns the change of the anchor spring's energy (never positive: an
        anchor only moves towards its point).
        """
        if pz >= GROUND_Z:
            self.anchor[i] = None
            return 0.0
        a = self.anchor[i]
        if a is None:
            self.anchor[i] = (px, py)
            self.new_touchdowns.append(max(0.0, -vz, -vz_before))
            return 0.0
        fn = max(0.0, self.k * (GROUND_Z - pz) - self.c * vz)
        rx, ry = px - a[0], py - a[1]
        stretch = math.hypot(rx, ry)
        if self.k_t * stretch <= self.mu_s * fn:
            return 0.0
        keep = self.mu_k * fn / self.k_t
        self.anchor[i] = (px - rx * keep / stretch, py - ry * keep / stretch)
        return 0.5 * self.k_t * (keep * keep - stretch * stretch)

    def spring_energy(self, i: int, px, py, pz) -> float:
        """Energy in point ``i``'s normal and anchor springs (J)."""
        e = 0.5 * self.k * (GROUND_Z - pz) ** 2 if pz < GROUND_Z else 0.0
        a = self.anchor[i]
        if a is not None:
            e += 0.5 * self.k_t * ((px - a[0]) ** 2 + (py - a[1]) ** 2)
        return e

    def take_touchdowns(self) -> list[float]:
        """The touchdown speeds since the last call (m/s, downward), and forget them."""
        out, self.new_touchdowns = self.new_touchdowns, []
        return out


class GroundContact:
    """The ground under the vehicle's gear points (in B) and under the load point.

    Parameters
    ----------
    params : VehicleParams
        ``gear_points``, ``ground_*``, ``anchor_*``, ``load_ground_*``, ``load_anchor_*``, ``friction_*``.
    """

    def __init__(self, params):
        self.gear_body = tuple(tuple(float(c) for c in r) for r in params.gear_points)   # in B
        self.reach = max(math.sqrt(x * x + y * y + z * z) for x, y, z in self.gear_body)
        self.gear = ContactPoints(params.ground_stiffness, params.ground_damping, params.anchor_stiffness,
                                  params.anchor_damping, params.friction_static, params.friction_kinetic,
                                  len(self.gear_body))
        self.load = ContactPoints(params.load_ground_stiffness, params.load_ground_damping,
                                  params.load_anchor_stiffness, params.load_anchor_damping,
                                  params.friction_static, params.friction_kinetic, 1)

    def _gear_points(self, q, qd):
        """Yield (i, r, P, V, R) for each gear point: body offset, world position and velocity (A.7), (2.39)."""
        phi, th, psi = float(q[3]), float(q[4]), float(q[5])
        cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th), math.cos(psi), math.sin(psi)
        R = ((cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf),
             (sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf),
             (-st, ct * sf, ct * cf))
        fd, td, pd = float(qd[3]), float(qd[4]), float(qd[5])
        wx, wy, wz = fd - st * pd, cf * td + sf * ct * pd, -sf * td + cf * ct * pd
        x, y, z, vx, vy, vz = float(q[0]), float(q[1]), float(q[2]), float(qd[0]), float(qd[1]), float(qd[2])
        for i, (rx, ry, rz) in enumerate(self.gear_body):
            ux, uy, uz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx     # omega x r
            P = (x + R[0][0] * rx + R[0][1] * ry + R[0][2] * rz, y + R[1][0] * rx + R[1][1] * ry + R[1][2] * rz,
                 z + R[2][0] * rx + R[2][1] * ry + R[2][2] * rz)
            V = (vx + R[0][0] * ux + R[0][1] * uy + R[0][2] * uz, vy + R[1][0] * ux + R[1][1] * uy + R[1][2] * uz,
                 vz + R[2][0] * ux + R[2][1] * uy + R[2][2] * uz)
            yield i, (rx, ry, rz), P, V, R

    def gear_generalized_force(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray | None:
        """Generalized force of the gear contacts on [x, y, z, phi, theta, psi] (6), or None if none touch.

        A world force F at body point r acts as [F, W_eta^T (r x R_IB^T F)],
        the same map as the thrust's columns of B(q) (2.53)-(2.59).
        """
        if q[2] - self.reach > GROUND_Z:
            return None
        Fx = Fy = Fz = tx = ty = tz = 0.0
        hit = False
        for i, (rx, ry, rz), P, V, R in self._gear_points(q, qd):
            f = self.gear.force(i, P[0], P[1], P[2], V[0], V[1], V[2])
            if f is None:
                continue
            hit = True
            fx, fy, fz = f
            Fx, Fy, Fz = Fx + fx, Fy + fy, Fz + fz
            bx = R[0][0] * fx + R[1][0] * fy + R[2][0] * fz          # R^T F
            by = R[0][1] * fx + R[1][1] * fy + R[2][1] * fz
            bz = R[0][2] * fx + R[1][2] * fy + R[2][2] * fz
            tx, ty, tz = tx + ry * bz - rz * by, ty + rz * bx - rx * bz, tz + rx * by - ry * bx
        if not hit:
            return None
        sf, cf = math.sin(float(q[3])), math.cos(float(q[3]))
        st, ct = math.sin(float(q[4])), math.cos(float(q[4]))
        return np.array([Fx, Fy, Fz, tx, cf * ty - sf * tz, -st * tx + sf * ct * ty + cf * ct * tz])   # W^T tau

    def load_force(self, p: np.ndarray, v: np.ndarray) -> np.ndarray | None:
        """World force of the ground on the load point (3), or None when it is above the ground."""
        f = self.load.force(0, float(p[0]), float(p[1]), float(p[2]), float(v[0]), float(v[1]), float(v[2]))
        return None if f is None else np.array(f)

    def end_substep(self, q, qd, p_load, v_load, qd_before=None, v_load_before=None) -> float:
        """Anchor updates after a substep (:meth:`ContactPoints.update_anchor`); their energy change (<= 0).

        ``qd_before``/``v_load_before``: the rates at the start of the substep, for touchdown speeds.
        """
        de = 0.0
        if q[2] - self.reach <= GROUND_Z or self.gear.touching:
            before = [V[2] for *_, V, _ in self._gear_points(q, qd_before)] if qd_before is not None else None
            for i, _, P, V, _ in self._gear_points(q, qd):
                de += self.gear.update_anchor(i, P[0], P[1], P[2], V[2], before[i] if before else 0.0)
        if p_load[2] < GROUND_Z or self.load.touching:
            vb = float(v_load_before[2]) if v_load_before is not None else 0.0
            de += self.load.update_anchor(0, float(p_load[0]), float(p_load[1]), float(p_load[2]), float(v_load[2]),
                                          vb)
        return de

    def any_gear_touching(self) -> bool:
        return self.gear.touching

    def spring_energy(self, q, p_load) -> float:
        """Energy in every contact spring (J)."""
        e = sum(self.gear.spring_energy(i, P[0], P[1], P[2]) for i, _, P, _, _ in self._gear_points(q, np.zeros(6)))
        return e + self.load.spring_energy(0, float(p_load[0]), float(p_load[1]), float(p_load[2]))


def rk4_growth(z: complex) -> float:
    """|R(z)| of the classical RK4, R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24."""
    return abs(1 + z + z * z / 2 + z ** 3 / 6 + z ** 4 / 24)


def contact_eigenvalues(M: np.ndarray, J: np.ndarray, k: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Eigenvalues of the linearised contact modes M x'' + J^T C J x' + J^T K J x = 0.

    ``J`` stacks the contact points' Jacobians (3 rows each), ``k`` and ``c``
    the per-row stiffness and damping.
    """
    n = M.shape[0]
    K = J.T @ (k[:, None] * J)
    C = J.T @ (c[:, None] * J)
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
    return np.linalg.eigvals(A)


def stable_substep(eigenvalues: np.ndarray) -> float:
    """The largest RK4 step h with |R(lambda h)| <= 1 for every eigenvalue (bisection, s)."""
    lam = np.asarray(eigenvalues)
    lam = lam[np.abs(lam) > 1e-9]
    if lam.size == 0:
        return math.inf
    lo, hi = 0.0, 10.0 / float(np.max(np.abs(lam)))
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if all(rk4_growth(complex(z) * mid) <= 1.0 + 1e-12 for z in lam):
            lo = mid
        else:
            hi = mid
    return lo


def check_contact_substep(params, mass_matrix_6: np.ndarray, substep: float, source: str = "params/vehicle.yaml"
                          ) -> float:
    """Refuse a substep beyond the RK4 stability limit of the resting contacts; return that limit.

    Stiff contact above the limit does not blow up, it chatters in a bounded
    cycle, which is why it is checked here and not left to show in a flight.
    The vehicle's limit uses its 6 x 6 rigid-body mass matrix at rest on the
    gear (all points touching), the load's its mass on one point.
    """
    limit = _contact_limit(params, np.ascontiguousarray(mass_matrix_6, dtype=float))
    if substep > limit:
        raise ParamError(source, "ground_stiffness",
                         f"the contact is unstable with the {substep * 1e3:g} ms substep: RK4's limit for these "
                         f"stiffnesses and dampings is {limit * 1e3:.1f} ms (lower sitl.substep or soften the contact)")
    return limit


_CONTACT_LIMITS: dict[tuple, float] = {}


def _contact_limit(params, mass_matrix_6: np.ndarray) -> float:
    """:func:`check_contact_substep` 's limit, computed once per set of the figures it depends on (a study builds
    thousands of vehicles of a few parameter sets)."""
    gear = np.array(params.gear_points, dtype=float)
    key = (gear.shape, gear.tobytes(), params.anchor_stiffness, params.anchor_damping, params.ground_stiffness,
           params.ground_damping, params.m4, params.load_ground_damping, params.load_ground_stiffness,
           params.load_anchor_damping, params.load_anchor_stiffness, mass_matrix_6.shape, mass_matrix_6.tobytes())
    limit = _CONTACT_LIMITS.get(key)
    if limit is None:
        if len(_CONTACT_LIMITS) >= 256:
            _CONTACT_LIMITS.clear()
        limit = _CONTACT_LIMITS[key] = _contact_limit_of(params, mass_matrix_6)
    return limit


def _contact_limit_of(params, mass_matrix_6: np.ndarray) -> float:
    """The smaller RK4 limit of the vehicle's gear modes and the load's contact modes (s)."""
    gear = np.array(params.gear_points, dtype=float)
    rows, kk, cc = [], [], []
    for r in gear:
        Jp = np.zeros((3, 6))
        Jp[:, :3] = np.eye(3)
        Jp[:, 3:] = -skew(r)                      # v = v_B + omega x r at level attitude
        rows.append(Jp)
        kk += [params.anchor_stiffness, params.anchor_stiffness, params.ground_stiffness]
        cc += [params.anchor_damping, params.anchor_damping, params.ground_damping]
    lam = contact_eigenvalues(mass_matrix_6, np.vstack(rows), np.array(kk), np.array(cc))
    m4 = params.m4
    lam_load = np.concatenate([np.roots([m4, params.load_ground_damping, params.load_ground_stiffness]),
                               np.roots([m4, params.load_anchor_damping, params.load_anchor_stiffness])])
    return min(stable_substep(lam), stable_substep(lam_load))
