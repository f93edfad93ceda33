"""The declarative schema of every parameter file in ``params/``.

One :class:`FileSpec` per file lists its keys (:class:`Key`: name, type, unit,
range, default or derivation, source in the thesis). The loader
(:mod:`configuration.loader`) reads, validates, overrides and derives every file
from these tables alone; the typed objects (``VehicleParams``, ``SensorParams``,
...) are built from what it returns.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import importlib

REQUIRED = object()   # sentinel: the file must give the key


@dataclass(frozen=True)
class FromCode:
    """A default that lives in code (``module.NAME``), imported when first needed."""

    target: str

    def value(self) -> Any:
        module, _, name = self.target.rpartition(".")
        return getattr(importlib.import_module(module), name)


@dataclass(frozen=True)
class Derived:
    """A value computed from other files unless the file or an override sets it.

    ``text`` is what ``config show`` prints as its source, ``inputs`` the
    ``namespace.key`` values it reads, ``fn`` maps the namespace -> values context
    to the value. ``settable`` False makes any explicit value an error.
    """

    text: str
    inputs: tuple[str, ...]
    fn: Callable[[dict[str, dict[str, Any]]], Any]
    settable: bool = True


@dataclass(frozen=True)
class Key:
    """One parameter.

    Attributes
    ----------
    name : str
    type : str
        ``float``, ``int``, ``bool``, ``str``, ``choice``, ``vector``, ``windows``
        (list of [t0, t1]), ``points`` (list of [x, y, z]), ``path`` (an existing file, relative to the project
        root) or ``tree`` (a nested mapping validated by its own loader).
    unit : str
    check : str or tuple, optional
        ``positive``, ``nonnegative``, ``("in", lo, hi)`` (closed) or ``("ge", lo)``.
    length : int, optional
        Number of elements of a ``vector``.
    choices : tuple of str, optional
        Allowed values of a ``choice``.
    default : Any
        Value when the file leaves the key out; :data:`REQUIRED` if it must
        be given, a :class:`Derived` if it is computed from other files.
    ref : str
        Where the number comes from (thesis equation, table or section).
    doc : str
        One line of meaning.
    """

    name: str
    type: str
    unit: str = ""
    check: Any = None
    length: int | None = None
    choices: tuple[str, ...] | Callable[[], tuple[str, ...]] | None = None
    default: Any = REQUIRED
    ref: str = ""
    doc: str = ""
    upper: bool = False

    @property
    def derived(self) -> Derived | None:
        return self.default if isinstance(self.default, Derived) else None

    def allowed(self) -> tuple[str, ...]:
        """The allowed values of a ``choice``."""
        return tuple(self.choices()) if callable(self.choices) else tuple(self.choices or ())


@dataclass(frozen=True)
class FileSpec:
    """The schema of one parameter file.

    ``what`` names the parameters in messages ("unknown vehicle parameter");
    ``moved`` maps a key that used to live in this file to where it lives now;
    ``checks`` are cross-key checks ``fn(values, source)`` run after the keys.
    """

    namespace: str
    filename: str
    what: str
    keys: tuple[Key, ...]
    moved: dict[str, str]
    checks: tuple[Callable[[dict[str, Any], str], None], ...] = ()
    aliases: tuple[str, ...] = ()

    @property
    def by_name(self) -> dict[str, Key]:
        return {k.name: k for k in self.keys}

    def key(self, name: str) -> Key | None:
        for k in self.keys:
            if k.name == name:
                return k
        return None


# ---------------------------------------------------------------------------- cross-key checks
def _check_thrust(v: dict[str, Any], src: str) -> None:
    from dynamics.config import ParamError

    if v["thrust_max"] <= v["thrust_min"]:
        raise ParamError(src, "thrust_max", "must exceed thrust_min")


def _check_friction(v: dict[str, Any], src: str) -> None:
    from dynamics.config import ParamError

    if v["friction_kinetic"] > v["friction_static"]:
        raise ParamError(src, "friction_kinetic", f"must not exceed friction_static ({v['friction_static']:g}), "
                                                  f"got {v['friction_kinetic']:g}")


def _check_gps_failsafe(v: dict[str, Any], src: str) -> None:
    from dynamics.config import ParamError

    if v["gps_land_s"] <= v["gps_hold_s"]:
        raise ParamError(src, "gps_land_s", "must exceed gps_hold_s")


def _check_h(v: dict[str, Any], src: str) -> None:
    """h = T_s / tau_s must be a positive integer (section 5.2)."""
    from dynamics.config import ParamError

    h = v["gps_period_s"] / v["tau_s"]
    if h < 1.0 - 1e-9 or abs(h - round(h)) > 1e-6:
        raise ParamError(src, "gps_period_s", f"T_s / tau_s must be a positive integer (section 5.2), got {h:g}")


# ---------------------------------------------------------------------------- vehicle.yaml
def _vec3(name, unit, check=None, ref="Table 2.1", doc=""):
    return Key(name, "vector", unit, check, length=3, ref=ref, doc=doc)


VEHICLE = FileSpec("vehicle", "vehicle.yaml", "vehicle", (
    Key("m1", "float", "kg", "positive", ref="Table 2.1", doc="main body"),
    Key("m2", "float", "kg", "positive", ref="Table 2.1", doc="right rotor group"),
    Key("m3", "float", "kg", "positive", ref="Table 2.1", doc="left rotor group"),
    Key("m4", "float", "kg", "positive", ref="Table 2.1", doc="suspended load"),
    _vec3("d1", "m", doc="B origin -> main-body CoM, in B"),
    _vec3("d2", "m", doc="B origin -> right rotor, in B"),
    _vec3("d3", "m", doc="B origin -> left rotor, in B"),
    _vec3("I1", "kg m^2", "positive", doc="main-body principal inertia"),
    _vec3("I2", "kg m^2", "positive", doc="right rotor group inertia in C2"),
    _vec3("I3", "kg m^2", "positive", doc="left rotor group inertia in C3"),
    _vec3("I4", "kg m^2", "positive", doc="load inertia in C4"),
    Key("l", "float", "m", "positive", ref="(2.1)", doc="load rod length"),
    Key("g", "float", "m/s^2", "positive", doc="gravity along -z"),
    Key("k_tau", "float", "N m s^2", "nonnegative", ref="(2.56)", doc="rotor drag-torque constant"),
    Key("b", "float", "N s^2", "positive", ref="(2.56)", doc="rotor thrust constant"),
    Key("beta", "float", "rad", ref="(2.53)-(2.54)", doc="rotor cant about x"),
    Key("mu", "vector", "N m/(rad/s)", "nonnegative", length=10, ref="(2.68)", doc="viscous friction diagonal"),
    Key("thrust_min", "float", "N", "nonnegative", ref="section 2.6"),
    Key("thrust_max", "float", "N", "positive", ref="section 2.6"),
    Key("servo_torque_max", "float", "N m", "positive", ref="section 2.6"),
    # the plant beyond the thesis's model (dynamics/tether.py, dynamics/contact.py)
    Key("tether", "choice", choices=("rod", "cable"), default="rod", ref="(2.1)",
        doc="rod: the thesis's massless rigid rod; cable: inextensible, goes slack"),
    Key("restitution", "float", "1", ("in", 0.0, 1.0), default=0.0, doc="cable re-tautening restitution (0: inelastic)"),
    Key("load_drag", "float", "N s^2/m^2", "nonnegative", default=0.0, doc="quadratic air drag of the free load"),
    Key("gear_points", "points", "m", default=((0.15, 0.2, -0.15), (0.15, -0.2, -0.15), (-0.15, 0.2, -0.15),
                                                (-0.15, -0.2, -0.15)), doc="landing-gear contact points in B"),
    Key("ground_stiffness", "float", "N/m", "positive", default=2000.0, doc="normal stiffness per gear point"),
    Key("ground_damping", "float", "N s/m", "nonnegative", default=10.0, doc="normal damping per gear point"),
    Key("anchor_stiffness", "float", "N/m", "positive", default=1000.0, doc="tangential stiction spring per gear point"),
    Key("anchor_damping", "float", "N s/m", "nonnegative", default=5.0, doc="tangential stiction damper per gear point"),
    Key("load_ground_stiffness", "float", "N/m", "positive", default=500.0, doc="normal stiffness under the load"),
    Key("load_ground_damping", "float", "N s/m", "nonnegative", default=2.0, doc="normal damping under the load"),
    Key("load_anchor_stiffness", "float", "N/m", "positive", default=250.0, doc="tangential stiction spring, load"),
    Key("load_anchor_damping", "float", "N s/m", "nonnegative", default=1.0, doc="tangential stiction damper, load"),
    Key("friction_static", "float", "1", "nonnegative", default=0.8, doc="Coulomb static friction coefficient"),
    Key("friction_kinetic", "float", "1", "nonnegative", default=0.6, doc="Coulomb kinetic friction coefficient"),
    Key("rotor_time_constant", "float", "s", "nonnegative", default=0.0, doc="first-order rotor thrust lag (0: ideal)"),
    Key("thrust_slew_rate", "float", "N/s", "nonnegative", default=0.0, doc="rotor thrust slew limit (0: none)"),
    Key("servo_speed_max", "float", "rad/s", "nonnegative", default=0.0,
        doc="tilt-servo no-load speed of its torque-speed line (0: ideal)"),
), moved={}, checks=(_check_thrust, _check_friction))

# ---------------------------------------------------------------------------- sensors.yaml
GPS = FileSpec("gps", "sensors.yaml", "sensor", (
    Key("rate_hz", "float", "Hz", "positive", ref="section 5.5", doc="GPS fix rate (home of the GPS period)"),
    Key("pos_sigma3_m", "float", "m", "nonnegative", ref="section 5.5", doc="position noise 3-sigma per axis"),
    Key("vel_sigma3_m_s", "float", "m/s", "nonnegative", ref="section 5.5", doc="velocity noise 3-sigma per axis"),
    Key("force_sigma3_n", "float", "N", "nonnegative", ref="section 5.5", doc="known-force noise 3-sigma"),
    Key("latency_s", "float", "s", "nonnegative", doc="delay from validity to delivery"),
    Key("dropout_prob", "float", "1", ("in", 0.0, 1.0), doc="probability a fix is lost"),
    Key("outages", "windows", "s", doc="scheduled outage windows [[t0, t1], ...]"),
    Key("home_lat_deg", "float", "deg", ("in", -90.0, 90.0), doc="WGS-84 latitude of home"),
    Key("home_lon_deg", "float", "deg", ("in", -180.0, 180.0), doc="WGS-84 longitude of home"),
    Key("home_alt_m", "float", "m", doc="height of home above the ellipsoid"),
    Key("satellites", "int", "1", ("in", 0, 255), doc="satellites visible (uint8)"),
    Key("baro_sigma3_m", "float", "m", "nonnegative", default=0.3,
        doc="barometric height noise 3-sigma (SCALED_PRESSURE each frame)"),
), moved={}, aliases=("sensors",))

# Keys of sensors.yaml the autopilot reads: what a real vehicle is told about its
# receiver (home, fix rate, datasheet accuracy); the rest is the SITL's fault injection.
AUTOPILOT_GPS_KEYS = ("rate_hz", "pos_sigma3_m", "vel_sigma3_m_s", "home_lat_deg", "home_lon_deg", "home_alt_m",
                      "baro_sigma3_m")

# ---------------------------------------------------------------------------- sitl.yaml
_SITL_PORT = FromCode("mavlink_contract.sim_link.SITL_PORT")   # the one home of the SITL port


def _laws() -> tuple[str, ...]:
    from mavlink_contract.modes import Law

    return tuple(Law.__members__)


_SITL_NOISE = (("attitude_sigma_rad", "rad", "roll, pitch, yaw"), ("gyro_sigma_rad_s", "rad/s", "body rates"),
               ("servo_sigma_rad", "rad", "tilt-servo angles"), ("servo_rate_sigma_rad_s", "rad/s", "servo rates"),
               ("load_sigma_rad", "rad", "load angles"), ("load_rate_sigma_rad_s", "rad/s", "load-angle rates"))

SITL = FileSpec("sitl", "sitl.yaml", "SITL", (
    Key("port", "int", "", ("in", 0, 65535), default=_SITL_PORT,
        ref="mavlink_contract.sim_link.SITL_PORT", doc="UDP port on 127.0.0.1 the SITL listens on"),
    Key("rate_hz", "float", "Hz", "positive", doc="frame rate of the simulator (must equal autopilot.rate_hz)"),
    Key("substep", "float", "s", "positive", doc="RK4 substep of the plant (capped at the frame period)"),
    Key("spawn", "choice", choices=("ground", "air"), default="ground",
        doc="ground: landed, disarmed, load on the ground; air: in hover at spawn_altitude_m"),
    Key("spawn_altitude_m", "float", "m", "positive", doc="spawn height above home with spawn: air"),
    Key("spawn_load_offset_m", "vector", "m", length=2, default=(0.0, 0.0),
        doc="spawn: ground: load's x, y on the ground relative to the hinge"),
    Key("crash_touchdown_speed_m_s", "float", "m/s", "positive", default=1.5,
        doc="a gear point touching down faster than this is a crash"),
    Key("crash_tilt_deg", "float", "deg", ("in", 0.0, 180.0), default=60.0,
        doc="tilt of the body z axis beyond this while on the ground is a crash"),
    Key("uncertainty", "float", "1", ("in)", 0.0, 1.0), default=0.0, ref="sections 3.4, 4.4.2",
        doc="true masses and inertias drawn within +-this fraction of nominal"),
    Key("seed", "int", "", ("in", 0, 2**63 - 1), default=0, doc="seeds the draw, the DGPS and the sensor noise"),
    Key("silent_hold_s", "float", "s", "positive", doc="real time: hold the last command when the autopilot is silent"),
    Key("peer_timeout_s", "float", "s", "positive", doc="silence of the autopilot before the SITL stops"),
    Key("lockstep_speedup", "float", "1", "nonnegative", default=0.0,
        ref="ArduPilot's SIM_SPEEDUP, PX4's PX4_SIM_SPEED_FACTOR",
        doc="lockstep: at most this many simulated seconds per wall second (0: as fast as the autopilot answers)"),
    Key("send_truth", "bool", doc="send the true state for the truth estimator"),
    *(Key(n, "float", u, "nonnegative", doc=f"1-sigma noise on the {d}") for n, u, d in _SITL_NOISE),
), moved={})

# ---------------------------------------------------------------------------- autopilot.yaml
AUTOPILOT = FileSpec("autopilot", "autopilot.yaml", "autopilot", (
    Key("rate_hz", "float", "Hz", "positive", doc="control rate (home of the control period)"),
    Key("sitl_port", "int", "", ("in", 0, 65535), default=_SITL_PORT,
        ref="mavlink_contract.sim_link.SITL_PORT", doc="UDP port of the SITL on 127.0.0.1"),
    Key("sysid", "int", "", ("in", 1, 255), doc="MAVLink system id"),
    Key("compid", "int", "", ("in", 1, 255), doc="MAVLink component id"),
    Key("law", "choice", choices=_laws, upper=True, doc="control law at start (parameter CTL_LAW in flight)"),
    Key("gains", "str", doc="cascade gain set of params/controllers.yaml"),
    Key("estimator", "choice", choices=("lkfui", "kf", "truth"), doc="position estimator"),
    Key("dstable_gains", "path", doc="DSTABLE gain file"),
    Key("hinf_gains", "path", doc="HINF gain file"),
    Key("gps_hold_s", "float", "s", "positive", doc="without a fix: hold and warn"),
    Key("gps_land_s", "float", "s", "positive", doc="without a fix: land (LAND on the estimate)"),
    Key("gcs_loss_s", "float", "s", "nonnegative", default=0.0,
        doc="no ground-station HEARTBEAT for this long in the air: RTL (0: off)"),
    Key("sitl_silent_s", "float", "s", "positive", doc="without a frame: stop commanding"),
    Key("mission_speed_m_s", "float", "m/s", "positive", doc="default speed along mission legs"),
    Key("acceptance_radius_m", "float", "m", "positive", doc="default waypoint acceptance radius"),
    Key("turn_time_s", "float", "s", "positive", doc="yaw turn at a corner"),
    Key("rtl_altitude_m", "float", "m", "positive", doc="altitude above home for RTL"),
    Key("landed_height_m", "float", "m", "positive", default=0.5,
        doc="a first position estimate below this height above home is a landed start: disarmed"),
    Key("servo_hold_kp", "float", "N m/rad", "nonnegative", default=0.05,
        doc="disarmed: tilt servos held at alpha = 0 by this stiffness (powered servos, motors off)"),
    Key("servo_hold_kd", "float", "N m s/rad", "nonnegative", default=0.0037,
        doc="disarmed: the servos' hold damping (critical for the rotor group's 7e-5 kg m^2)"),
    Key("takeoff_altitude_m", "float", "m", "positive", default=5.0,
        doc="take-off altitude above home when the command gives none (NaN)"),
    Key("takeoff_speed_m_s", "float", "m/s", "positive", default=0.5, doc="climb speed of take-off and RTL"),
    Key("load_clearance_m", "float", "m", "positive", default=0.5,
        doc="load height above the ground at the take-off pause and where the landing crawl starts"),
    Key("swing_settle_deg", "float", "deg", "positive", default=3.0,
        doc="take-off pause: the swing is settled within this of hover (rates within 3x per s)"),
    Key("swing_settle_s", "float", "s", "positive", default=1.0, doc="take-off pause: settled this long"),
    Key("swing_settle_timeout_s", "float", "s", "positive", default=15.0,
        doc="take-off pause: climb on after this even if the swing has not settled"),
    Key("land_speed_m_s", "float", "m/s", "positive", default=0.5, doc="descent speed down to the crawl"),
    Key("land_crawl_speed_m_s", "float", "m/s", "positive", default=0.2,
        doc="descent speed from the load's clearance height to touchdown"),
    Key("land_detect_s", "float", "s", "positive", default=1.0, doc="land detector: conditions held this long"),
    Key("land_max_speed_m_s", "float", "m/s", "positive", default=0.15,
        doc="land detector: vertical speed below this (horizontal below twice it)"),
    Key("land_thrust_frac", "float", "1", ("in", 0.05, 1.0), default=0.8,
        doc="land detector: thrust below this fraction of the hover thrust without the load"),
    Key("disarm_land_s", "float", "s", "positive", default=2.0, doc="disarm this long after touchdown"),
    Key("disarm_preflight_s", "float", "s", "positive", default=10.0,
        doc="armed on the ground without a take-off: disarm after this"),
    Key("prearm_max_sigma_m", "float", "m", "positive", default=0.3,
        doc="pre-arm: largest position sigma of the estimate"),
    Key("prearm_max_tilt_deg", "float", "deg", ("in", 0.0, 90.0), default=10.0, doc="pre-arm: largest tilt"),
), moved={"mode": "the control law at start is autopilot.law (flight modes are chosen in flight)",
          "gps_descend_s": "renamed autopilot.gps_land_s: without a fix the vehicle lands",
          "descend_rate_m_s": "the GPS failsafe lands at autopilot.land_speed_m_s / land_crawl_speed_m_s",
          "spawn_altitude_m": "the spawn altitude lives in params/sitl.yaml (sitl.spawn_altitude_m); "
                              "the autopilot is not told where the vehicle spawns"},
    checks=(_check_gps_failsafe,))


# ---------------------------------------------------------------------------- estimator.yaml
def _r_diag(ctx):
    g = ctx["gps"]
    sp, sv = g["pos_sigma3_m"] / 3.0, g["vel_sigma3_m_s"] / 3.0
    return (sp * sp,) * 3 + (sv * sv,) * 3


ESTIMATOR = FileSpec("estimator", "estimator.yaml", "estimator", (
    Key("filter", "choice", choices=("lkfui", "lkf"), ref="(5.32)-(5.33)", doc="constrained or classic gain"),
    Key("tau_s", "float", "s", "positive", ref="(5.37)", doc="controller period of the prediction",
        default=Derived("1 / autopilot.rate_hz", ("autopilot.rate_hz",),
                        lambda c: 1.0 / c["autopilot"]["rate_hz"], settable=False)),
    Key("gps_period_s", "float", "s", "positive", ref="section 5.2", doc="GPS period T_s",
        default=Derived("1 / gps.rate_hz", ("gps.rate_hz",), lambda c: 1.0 / c["gps"]["rate_hz"])),
    Key("g_matrix", "choice", choices=("Ts", "tau_s"), ref="(5.7)-(5.8)", doc="G of the known input"),
    Key("mass_kg", "float", "kg", "positive", ref="(5.7)", doc="mass in B",
        default=Derived("vehicle.m1 + m2 + m3 + m4", ("vehicle.m1", "vehicle.m2", "vehicle.m3", "vehicle.m4"),
                        lambda c: sum(c["vehicle"][k] for k in ("m1", "m2", "m3", "m4")))),
    Key("gravity_m_s2", "float", "m/s^2", "nonnegative", doc="gravity removed from the known force",
        default=Derived("vehicle.g", ("vehicle.g",), lambda c: c["vehicle"]["g"])),
    Key("q_diag", "vector", "m^2, (m/s)^2", "nonnegative", length=6, ref="(5.25), (5.38)",
        doc="process noise Q (5.38): the classic KF's, the LKFUI's with q_model diag"),
    Key("q_model", "choice", choices=("white_force", "diag"), ref="(5.8), (5.25)",
        doc="LKFUI's Q: of a white force of force_sigma_n, or diag(q_diag)"),
    Key("force_sigma_n", "float", "N", "nonnegative", ref="section 5.5",
        doc="1-sigma white unknown force per axis and step (known-force noise + model error)"),
    Key("r_diag", "vector", "m^2, (m/s)^2", "positive", length=6, ref="(5.26), section 5.5",
        doc="GPS noise R", default=Derived("(gps.pos_sigma3_m / 3)^2 x3, (gps.vel_sigma3_m_s / 3)^2 x3",
                                           ("gps.pos_sigma3_m", "gps.vel_sigma3_m_s"), _r_diag)),
    Key("p0_diag", "vector", "m^2, (m/s)^2", "positive", length=6, ref="section 5.2", doc="initial covariance"),
    Key("d0", "vector", "N", length=3, ref="section 5.2", doc="initial disturbance estimate"),
    Key("gap_factor", "float", "1", ("ge", 1.0), doc="predicting through a gap after gap_factor * T_s"),
    Key("history_s", "float", "s", "positive", doc="how far back a late fix is replayed"),
    Key("gap_disturbance_window_s", "float", "s", "positive", doc="mean of d_hat through a gap"),
    Key("baro_r_m2", "float", "m^2", "positive", doc="barometric height noise R (fused while the DGPS is lost)",
        default=Derived("max((gps.baro_sigma3_m / 3)^2, 1e-6)", ("gps.baro_sigma3_m",),
                        lambda c: max((c["gps"]["baro_sigma3_m"] / 3.0) ** 2, 1e-6))),
), moved={}, checks=(_check_h,))

# ---------------------------------------------------------------------------- controllers.yaml
CONTROLLERS = FileSpec("controllers", "controllers.yaml", "controller", (
    Key("default_gain_set", "str", doc="gain set used unless --gains names another"),
    Key("defaults", "tree", doc="options every gain set inherits"),
    Key("gain_sets", "tree", ref="Tables 4.2-4.4, 5.1", doc="named gain sets"),
), moved={"rate_hz": "the control rate lives in params/autopilot.yaml (autopilot.rate_hz); "
                     "controllers.yaml must not restate it"})

SPECS: dict[str, FileSpec] = {s.namespace: s for s in (VEHICLE, GPS, SITL, AUTOPILOT, ESTIMATOR, CONTROLLERS)}
NAMESPACES: tuple[str, ...] = tuple(SPECS)
ALIASES: dict[str, str] = {a: s.namespace for s in SPECS.values() for a in s.aliases}

# Which files each command reads (the autopilot reads only AUTOPILOT_GPS_KEYS of sensors.yaml).
COMMAND_FILES: dict[str, tuple[str, ...]] = {
    "equilibrium": ("vehicle",),
    "design": ("vehicle",),
    "poles": ("vehicle", "autopilot", "controllers"),
    "sitl": ("vehicle", "gps", "sitl"),
    "autopilot": ("vehicle", "gps", "autopilot", "estimator", "controllers"),
    "sim": NAMESPACES,
    "sweep": NAMESPACES,
    "launch": NAMESPACES,
}


# ---------------------------------------------------------------------------- the reference page
def _range_text(check) -> str:
    if check == "positive":
        return "> 0"
    if check == "nonnegative":
        return ">= 0"
    if isinstance(check, tuple):
        kind, lo, *rest = check
        if kind == "ge":
            return f">= {lo:g}"
        return f"[{lo:g}, {rest[0]:g}" + (")" if kind == "in)" else "]")
    return ""


def _absent_text(key: Key) -> str:
    d = key.default
    if d is REQUIRED:
        return "required"
    if isinstance(d, Derived):
        return f"derived: {d.text}" + ("" if d.settable else " (not settable)")
    if isinstance(d, FromCode):
        return f"`{d.target}`"
    if isinstance(d, bool):
        return str(d).lower()
    if isinstance(d, (tuple, list)):
        return str([list(v) if isinstance(v, tuple) else v for v in d])
    return str(d)


def _type_text(key: Key) -> str:
    if key.type == "choice":
        return "choice " + "/".join(key.allowed())
    if key.type == "vector":
        return f"vector[{key.length}]"
    return key.type


def markdown_table(spec: FileSpec) -> str:
    """The key table of one file for docs/configuration.md (kept in sync by a test)."""
    rows = ["| key | type | unit | range | when absent | source |", "|---|---|---|---|---|---|"]
    for k in spec.keys:
        rows.append(f"| `{k.name}` | {_type_text(k)} | {k.unit} | {_range_text(k.check)} | {_absent_text(k)} | "
                    f"{k.ref} |")
    return "\n".join(rows)
