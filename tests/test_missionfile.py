"""Mission files (.plan / QGC WPL 110 / YAML) and mission-item validation."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from ground.missionfile import (
    Home,
    Mission,
    MissionFileError,
    convert,
    detect_format,
    dumps_mission,
    load_mission,
    loads_mission,
    save_mission,
)
from mavlink_contract.mission import (
    SUPPORTED_COMMANDS,
    MissionItem,
    items_equal,
    mission_result,
    validate_item,
)

MISSIONS_DIR = Path(__file__).resolve().parent.parent / "missions"
NAMES = ("square", "pendulum-line", "survey")
EXTS = (".plan", ".waypoints", ".yaml")
HOME = Home(-19.8690, -43.9650, 800.0)

sys.path.insert(0, str(MISSIONS_DIR))
_dwb, sys.dont_write_bytecode = sys.dont_write_bytecode, True  # keep missions/ free of __pycache__
import make_missions  # noqa: E402
sys.dont_write_bytecode = _dwb


def _same(a, b):
    return a == b or (math.isnan(a) and math.isnan(b))


def assert_items_match(a: list[MissionItem], b: list[MissionItem]):
    """Same commands/frames/flags/params, lat/lon to 1e-7 deg, alt to 1 mm."""
    assert len(a) == len(b)
    for i, (p, q) in enumerate(zip(a, b)):
        assert (p.seq, p.command, p.frame, p.current, p.autocontinue, p.mission_type) == \
               (q.seq, q.command, q.frame, q.current, q.autocontinue, q.mission_type), i
        for k in range(4):
            assert _same(p.params[k], q.params[k]), (i, k, p.params[k], q.params[k])
        assert abs(p.lat_deg - q.lat_deg) <= 1e-7 and abs(p.lon_deg - q.lon_deg) <= 1e-7, i
        assert (math.isnan(p.z) and math.isnan(q.z)) or abs(p.z - q.z) <= 1e-3, i


def local_offset(item: MissionItem):
    """Inverse of make_missions' flat-earth step: (east, north) metres from HOME."""
    lat0, lon0, e2, a = math.radians(HOME.lat), HOME.lon, make_missions.WGS84_E2, make_missions.WGS84_A
    s2 = math.sin(lat0) ** 2
    r_m = a * (1 - e2) / (1 - e2 * s2) ** 1.5
    r_n = a / math.sqrt(1 - e2 * s2)
    h = HOME.alt + item.z
    north = math.radians(item.lat_deg - HOME.lat) * (r_m + h)
    east = math.radians(item.lon_deg - lon0) * (r_n + h) * math.cos(lat0)
    return east, north


# --- shipped missions ---------------------------------------------------------------

@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("ext", EXTS)
def test_shipped_file_loads(name, ext):
    m = load_mission(MISSIONS_DIR / f"{name}{ext}")
    assert m.items, "empty mission"
    assert m.home == HOME
    assert [it.seq for it in m.items] == list(range(len(m.items)))
    for it in m.items:
        assert validate_item(it) == []
        assert mission_result(it) == mavlink.MAV_MISSION_ACCEPTED
        if it.positional:
            assert it.frame in (mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                                mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)


@pytest.mark.parametrize("name", NAMES)
def test_three_formats_load_to_same_items(name):
    loaded = [load_mission(MISSIONS_DIR / f"{name}{ext}") for ext in EXTS]
    for m in loaded[1:]:
        assert len(m.items) == len(loaded[0].items)
        assert all(items_equal(a, b) for a, b in zip(loaded[0].items, m.items))
        assert m.home == loaded[0].home


def test_shipped_files_are_up_to_date(tmp_path):
    written = make_missions.main(tmp_path)
    assert len(written) == 9
    for p in written:
        assert p.read_text() == (MISSIONS_DIR / p.name).read_text(), \
            f"missions/{p.name} is stale: run missions/make_missions.py"


def test_square_mission():
    items = load_mission(MISSIONS_DIR / "square.yaml").items
    assert items[0].command == mavlink.MAV_CMD_DO_CHANGE_SPEED and items[0].param2 == 0.5
    wps = items[1:]
    assert len(wps) == 5 and all(w.command == mavlink.MAV_CMD_NAV_WAYPOINT for w in wps)
    assert all(w.z == 10.0 for w in wps)
    pts = [local_offset(w) for w in wps]
    expect = [(0, 0), (2.5, 0), (2.5, 2.5), (0, 2.5), (0, 0)]
    for (e, n), (ex, ny) in zip(pts, expect):
        assert abs(e - ex) < 0.01 and abs(n - ny) < 0.01  # degE7 quantisation ~1 cm
    assert items_equal(wps[0].with_seq(0), wps[-1].with_seq(0))


def test_pendulum_line_mission():
    items = load_mission(MISSIONS_DIR / "pendulum-line.plan").items
    assert [it.command for it in items] == [mavlink.MAV_CMD_DO_CHANGE_SPEED, mavlink.MAV_CMD_NAV_WAYPOINT]
    assert items[0].param2 == pytest.approx(0.05 * math.sqrt(3), abs=1e-9)
    e, n = local_offset(items[1])
    assert abs(e - 3) < 0.01 and abs(n - 3) < 0.01 and items[1].z == pytest.approx(13.0)


def test_survey_mission():
    items = load_mission(MISSIONS_DIR / "survey.waypoints").items
    assert items[0].command == mavlink.MAV_CMD_DO_CHANGE_SPEED and items[0].param2 == 1.0
    assert items[-1].command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
    wps = [it for it in items if it.command == mavlink.MAV_CMD_NAV_WAYPOINT]
    assert len(wps) == 12
    assert wps[0].param1 > 0 and all(w.param1 == 0 for w in wps[1:])
    pts = [local_offset(w) for w in wps]
    es, ns = [p[0] for p in pts], [p[1] for p in pts]
    assert max(es) - min(es) == pytest.approx(20, abs=0.02)
    assert max(ns) - min(ns) == pytest.approx(10, abs=0.02)
    assert all(w.z == 10.0 for w in wps)


# --- round trip -------------------------------------------------------------------------

def _rich_mission() -> Mission:
    W = MissionItem
    items = [
        W.change_speed(0, 0.0866),
        W.waypoint(1, -19.8690001, -43.9650001, 10.0011, hold=2.5, accept_radius=0.2),
        W.from_degrees(2, mavlink.MAV_CMD_NAV_WAYPOINT, 89.9999999, 179.9999999, 812.3456,
                       frame=mavlink.MAV_FRAME_GLOBAL, param1=0, param2=1, param3=0.5, param4=90),
        W.from_degrees(3, mavlink.MAV_CMD_NAV_WAYPOINT, -90.0, -180.0, -3.25,
                       frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, param4=float("nan"),
                       autocontinue=0),
        W.loiter_time(4, -19.87, -43.96, 15.0, time_s=12.0, radius=3.0,
                      frame=mavlink.MAV_FRAME_GLOBAL_INT),
        W.takeoff(5, -19.869, -43.965, 5.0),
        W.set_mode(6, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 0),
        W(seq=7, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, command=mavlink.MAV_CMD_DO_CHANGE_SPEED,
          param1=0, param2=2.0, param3=50, x=123, y=-456, z=7.0),  # Mission Planner style DO item
        W.return_to_launch(8),
    ]
    return Mission(items, HOME, cruise_speed=1.5, hover_speed=0.7)


def test_round_trip_plan_yaml_wpl_plan(tmp_path):
    original = _rich_mission()
    for it in original.items:
        assert validate_item(it) == [], it
    p0 = tmp_path / "a.plan"
    save_mission(original, p0)
    convert(p0, tmp_path / "b.yaml")
    convert(tmp_path / "b.yaml", tmp_path / "c.waypoints")
    convert(tmp_path / "c.waypoints", tmp_path / "d.plan")
    final = load_mission(tmp_path / "d.plan")
    assert_items_match(original.items, load_mission(p0).items)
    assert_items_match(original.items, final.items)
    assert all(items_equal(a, b) for a, b in zip(original.items, final.items))  # in fact exact
    assert final.home == HOME
    for p in ("b.yaml", "c.waypoints"):
        m = load_mission(tmp_path / p)
        assert_items_match(original.items, m.items)
        assert m.home == HOME


def test_plan_structure():
    doc = json.loads(dumps_mission(_rich_mission(), "plan"))
    assert doc["fileType"] == "Plan" and doc["version"] == 1 and "groundStation" in doc
    m = doc["mission"]
    assert m["version"] == 2 and m["plannedHomePosition"] == [HOME.lat, HOME.lon, HOME.alt]
    assert m["cruiseSpeed"] == 1.5 and m["hoverSpeed"] == 0.7
    assert {"firmwareType", "vehicleType"} <= set(m)
    assert doc["geoFence"] == {"version": 2, "polygons": [], "circles": []}
    assert doc["rallyPoints"] == {"version": 2, "points": []}
    for i, it in enumerate(m["items"]):
        assert it["type"] == "SimpleItem" and it["doJumpId"] == i + 1 and len(it["params"]) == 7
        assert "AMSLAltAboveTerrain" in it and isinstance(it["autoContinue"], bool)
    assert m["items"][3]["params"][3] is None  # NaN -> null
    assert m["items"][1]["params"][4:] == [-19.8690001, -43.9650001, 10.0011]


def test_wpl_home_line_and_tabs():
    text = dumps_mission(_rich_mission(), "wpl")
    lines = text.splitlines()
    assert lines[0] == "QGC WPL 110"
    home = lines[1].split("\t")
    assert len(home) == 12 and home[0] == "0" and [float(v) for v in home[8:11]] == list(HOME)
    assert [ln.split("\t")[0] for ln in lines[2:]] == [str(i) for i in range(1, 10)]
    m = loads_mission(text, "wpl")
    assert m.home == HOME and len(m.items) == 9 and m.items[0].seq == 0


def test_no_home_round_trips_as_none():
    m = Mission([MissionItem.return_to_launch(0)])
    for fmt in ("plan", "wpl", "yaml"):
        back = loads_mission(dumps_mission(m, fmt), fmt)
        assert back.home is None and len(back.items) == 1


def test_format_detection_by_content(tmp_path):
    src = _rich_mission()
    for fmt in ("plan", "wpl", "yaml"):
        p = tmp_path / f"mission_{fmt}.dat"
        p.write_text(dumps_mission(src, fmt))
        assert detect_format(p, p.read_text()) == fmt
        assert_items_match(src.items, load_mission(p).items)
    assert detect_format("x.PLAN") == "plan" and detect_format("x.txt") == "wpl"
    assert detect_format("x.yml") == "yaml"


def test_yaml_readable_names_and_defaults(tmp_path):
    p = tmp_path / "m.yaml"
    p.write_text(
        "home: {lat: -19.869, lon: -43.965, alt: 800}\n"
        "items:\n"
        "  - {command: CHANGE_SPEED, speed: 1.0}\n"
        "  - {command: WAYPOINT, lat: -19.869, lon: -43.965, alt: 10, hold: 0, accept_radius: 0.2,"
        " frame: GLOBAL_RELATIVE_ALT}\n"
        "  - {command: MAV_CMD_NAV_LOITER_TIME, lat: -19.869, lon: -43.965, alt: 10, time: 3}\n"
        "  - {command: 20}\n")
    m = load_mission(p)
    a, b, c, d = m.items
    assert (a.command, a.frame, a.param1, a.param2, a.param3) == (178, 2, 1.0, 1.0, -1.0)
    assert (b.command, b.frame, b.param2, b.x, b.y, b.z) == (16, 3, 0.2, -198690000, -439650000, 10.0)
    assert math.isnan(b.param4)  # default yaw: keep yaw mode
    assert (c.command, c.param1) == (19, 3.0)
    assert (d.command, d.frame) == (20, mavlink.MAV_FRAME_MISSION)
    assert m.home == HOME


def test_non_strict_passes_unknown_command(tmp_path):
    p = tmp_path / "m.waypoints"
    p.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t0\t0\t0\t1\n"
                 "1\t0\t2\t206\t5\t0\t1\t0\t0\t0\t0\t1\n")  # DO_SET_CAM_TRIGG_DIST
    with pytest.raises(MissionFileError, match=r"line 3: unsupported command 206"):
        load_mission(p)
    m = load_mission(p, strict=False)
    assert m.items[0].command == 206 and mission_result(m.items[0]) == mavlink.MAV_MISSION_UNSUPPORTED
    convert(p, tmp_path / "m.yaml", strict=False)
    assert load_mission(tmp_path / "m.yaml", strict=False).items[0].param1 == 5.0


# --- bad input ----------------------------------------------------------------------------

WPL_HOME = "0\t1\t0\t16\t0\t0\t0\t0\t-19.869\t-43.965\t800\t1\n"
WPL_OK = "1\t0\t3\t16\t0\t0.2\t0\t0\t-19.869\t-43.965\t10\t1\n"


def _plan(items, **mission):
    m = {"version": 2, "firmwareType": 0, "vehicleType": 21, "cruiseSpeed": 1, "hoverSpeed": 1,
         "plannedHomePosition": [-19.869, -43.965, 800], "items": items}
    m.update(mission)
    return json.dumps({"fileType": "Plan", "version": 1, "groundStation": "x", "mission": m,
                       "geoFence": {"version": 2, "polygons": [], "circles": []},
                       "rallyPoints": {"version": 2, "points": []}}, indent=1)


def _si(command=16, frame=3, params=(0, 0, 0, None, -19.869, -43.965, 10), **kw):
    d = {"type": "SimpleItem", "command": command, "frame": frame, "params": list(params),
         "autoContinue": True, "doJumpId": 1, "AMSLAltAboveTerrain": None}
    d.update(kw)
    return d


BAD = [
    # (file name, content, [substrings the message must contain])
    ("hdr.waypoints", "QGC WPL 100\n" + WPL_HOME, ["line 1", "wrong header"]),
    ("hdr2.waypoints", "\n\nhello\n", ["line 3", "wrong header"]),
    ("empty.waypoints", "", ["line 1", "empty file"]),
    ("count.waypoints", "QGC WPL 110\n" + WPL_HOME + "1\t0\t3\t16\t0\t0\t0\t-19.869\t-43.965\t10\t1\n",
     ["line 3", "expected 12", "got 11"]),
    ("nonnum.waypoints", "QGC WPL 110\n" + WPL_HOME + WPL_OK.replace("0.2", "abc"),
     ["line 3", "non-numeric param2", "'abc'"]),
    ("nonint.waypoints", "QGC WPL 110\n" + WPL_HOME + WPL_OK.replace("\t16\t", "\t16.5\t"),
     ["line 3", "command", "not an integer"]),
    ("lat.waypoints", "QGC WPL 110\n" + WPL_HOME + WPL_OK + WPL_OK.replace("1\t0", "2\t0", 1)
     .replace("-19.869", "95.5"), ["line 4", "latitude", "outside [-90, 90]"]),
    ("lon.waypoints", "QGC WPL 110\n" + WPL_HOME + WPL_OK.replace("-43.965", "-190"),
     ["line 3", "longitude", "outside [-180, 180]"]),
    ("homelat.waypoints", "QGC WPL 110\n" + WPL_HOME.replace("-19.869", "-91"),
     ["line 2", "home latitude"]),
    ("frame.waypoints", "QGC WPL 110\n" + WPL_HOME + WPL_OK.replace("\t3\t16", "\t1\t16"),
     ["line 3", "unsupported frame 1", "MAV_FRAME_LOCAL_NED"]),
    ("cmd.waypoints", "QGC WPL 110\n" + WPL_HOME + WPL_OK.replace("\t16\t", "\t183\t"),
     ["line 3", "unsupported command 183"]),
    ("seq.waypoints", "QGC WPL 110\n" + WPL_HOME + WPL_OK.replace("1\t0", "3\t0", 1),
     ["line 3", "sequence number 3, expected 1"]),
    ("nohome.waypoints", "QGC WPL 110\n" + WPL_OK, ["line 2", "expected 0", "home"]),
    ("alt.waypoints", "QGC WPL 110\n" + WPL_HOME + WPL_OK.replace("\t10\t", "\t20000\t"),
     ["line 3", "altitude"]),
    ("json.plan", '{"fileType": "Plan",\n "version": 1,,\n}', ["line 2", "malformed JSON"]),
    ("type.plan", json.dumps({"fileType": "Mission", "version": 1}), ["fileType", "'Plan'"]),
    ("complex.plan", _plan([_si(), {"type": "ComplexItem", "complexItemType": "survey"}]),
     ["mission.items[1]", "ComplexItem (survey)"]),
    ("plancmd.plan", _plan([_si(), _si(), _si(command=31)]), ["mission.items[2]", "unsupported command 31"]),
    ("planlat.plan", _plan([_si(params=(0, 0, 0, 0, -90.5, 0, 10))]), ["mission.items[0]", "latitude"]),
    ("planlon.plan", _plan([_si(params=(0, 0, 0, 0, 0, 180.5, 10))]), ["mission.items[0]", "longitude"]),
    ("plannull.plan", _plan([_si(params=(0, 0, 0, 0, None, 0, 10))]), ["mission.items[0]", "latitude"]),
    ("planframe.plan", _plan([_si(frame=10)]), ["mission.items[0]", "unsupported frame 10"]),
    ("planwpframe.plan", _plan([_si(frame=2)]), ["mission.items[0]", "unsupported frame 2"]),
    ("planparams.plan", _plan([_si(params=(0, 0, 0))]), ["mission.items[0]", "list of 7"]),
    ("planstr.plan", _plan([_si(params=(0, "x", 0, 0, 0, 0, 0))]), ["mission.items[0]", "non-numeric param2"]),
    ("planver.plan", _plan([_si()], version=1), ["mission.version", "expected 2"]),
    ("planhome.plan", _plan([_si()], plannedHomePosition=[100, 0, 0]),
     ["mission.plannedHomePosition", "home latitude"]),
    ("yaml.yaml", "items:\n  - {command: WAYPOINT, lat: 1\n  - x\n", ["malformed YAML", "line"]),
    ("yname.yaml", "items:\n  - {command: CHANGE_SPEED, speed: 1}\n  - {command: WAYPIONT, lat: 0, lon: 0, alt: 1}\n",
     ["items[1]", "unknown command name 'WAYPIONT'"]),
    ("ykey.yaml", "items:\n  - {command: WAYPOINT, lat: 0, lon: 0, alt: 1, hodl: 3}\n",
     ["items[0]", "unknown key 'hodl'"]),
    ("ylat.yaml", "items:\n  - {command: WAYPOINT, lat: -91, lon: 0, alt: 1}\n", ["items[0]", "latitude"]),
    ("ylon.yaml", "items:\n  - {command: WAYPOINT, lat: 0, lon: 200, alt: 1}\n", ["items[0]", "longitude"]),
    ("ymiss.yaml", "items:\n  - {command: WAYPOINT, lat: 0, alt: 1}\n", ["items[0]", "missing lon"]),
    ("ynum.yaml", "items:\n  - {command: WAYPOINT, lat: 0, lon: 0, alt: high}\n",
     ["items[0]", "non-numeric alt"]),
    ("yframe.yaml", "items:\n  - {command: WAYPOINT, lat: 0, lon: 0, alt: 1, frame: BODY}\n",
     ["items[0]", "unknown frame name"]),
    ("yframe2.yaml", "items:\n  - {command: WAYPOINT, lat: 0, lon: 0, alt: 1, frame: LOCAL_NED}\n",
     ["items[0]", "unsupported frame 1"]),
    ("yspeed.yaml", "items:\n  - {command: CHANGE_SPEED, speed: 0}\n", ["items[0]", "speed"]),
    ("ytop.yaml", "- 1\n- 2\n", ["not a mission YAML"]),
    ("yhome.yaml", "home: {lat: 0, lon: 181, alt: 0}\nitems: []\n", ["home", "home longitude"]),
    ("unknown.dat", "hello world\n", ["unknown format"]),
]


@pytest.mark.parametrize("fname,content,expect", BAD, ids=[b[0] for b in BAD])
def test_bad_input(tmp_path, fname, content, expect):
    p = tmp_path / fname
    p.write_text(content)
    with pytest.raises(MissionFileError) as ei:
        load_mission(p)
    msg = str(ei.value)
    assert isinstance(ei.value, ValueError)
    assert "\n" not in msg
    assert msg.startswith(str(p)), msg
    for s in expect:
        assert s in msg, f"{s!r} not in {msg!r}"


def test_save_unknown_extension(tmp_path):
    with pytest.raises(MissionFileError, match="unknown format"):
        save_mission(_rich_mission(), tmp_path / "m.kml")
    with pytest.raises(MissionFileError, match="unknown format"):
        loads_mission("", "kml")


def test_not_utf8(tmp_path):
    p = tmp_path / "m.waypoints"
    p.write_bytes(b"QGC WPL 110\n\xff\xfe\x00")
    with pytest.raises(MissionFileError, match="not a UTF-8"):
        load_mission(p)


# --- validate_item / MAV_MISSION_RESULT -----------------------------------------------------

def _wp(**kw):
    base = dict(seq=0, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, command=mavlink.MAV_CMD_NAV_WAYPOINT,
                x=-198690000, y=-439650000, z=10.0)
    base.update(kw)
    return MissionItem(**base)


@pytest.mark.parametrize("item,result", [
    (_wp(), mavlink.MAV_MISSION_ACCEPTED),
    (_wp(frame=mavlink.MAV_FRAME_GLOBAL), mavlink.MAV_MISSION_ACCEPTED),
    (_wp(frame=mavlink.MAV_FRAME_GLOBAL_INT), mavlink.MAV_MISSION_ACCEPTED),
    (_wp(frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT), mavlink.MAV_MISSION_ACCEPTED),
    (_wp(frame=mavlink.MAV_FRAME_LOCAL_NED), mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
    (_wp(frame=mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT), mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
    (_wp(frame=mavlink.MAV_FRAME_MISSION), mavlink.MAV_MISSION_UNSUPPORTED_FRAME),  # positional
    (_wp(frame=99), mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
    (_wp(command=mavlink.MAV_CMD_DO_SET_SERVO), mavlink.MAV_MISSION_UNSUPPORTED),
    (_wp(command=mavlink.MAV_CMD_DO_JUMP, frame=mavlink.MAV_FRAME_MISSION), mavlink.MAV_MISSION_UNSUPPORTED),
    (_wp(x=900_000_001), mavlink.MAV_MISSION_INVALID_PARAM5_X),
    (_wp(x=-900_000_001), mavlink.MAV_MISSION_INVALID_PARAM5_X),
    (_wp(y=1_800_000_001), mavlink.MAV_MISSION_INVALID_PARAM6_Y),
    (_wp(y=-1_800_000_001), mavlink.MAV_MISSION_INVALID_PARAM6_Y),
    (_wp(x=900_000_000, y=-1_800_000_000), mavlink.MAV_MISSION_ACCEPTED),
    (_wp(z=10001.0), mavlink.MAV_MISSION_INVALID_PARAM7),
    (_wp(z=-1000.5), mavlink.MAV_MISSION_INVALID_PARAM7),
    (_wp(z=float("nan")), mavlink.MAV_MISSION_INVALID_PARAM7),
    (_wp(param1=-1.0), mavlink.MAV_MISSION_INVALID_PARAM1),
    (_wp(param2=-0.1), mavlink.MAV_MISSION_INVALID_PARAM2),
    (_wp(param4=float("nan")), mavlink.MAV_MISSION_ACCEPTED),
    (_wp(mission_type=mavlink.MAV_MISSION_TYPE_FENCE), mavlink.MAV_MISSION_INVALID),
    (MissionItem.return_to_launch(0), mavlink.MAV_MISSION_ACCEPTED),
    (MissionItem.change_speed(0, 0.5), mavlink.MAV_MISSION_ACCEPTED),
    (MissionItem.change_speed(0, -1), mavlink.MAV_MISSION_ACCEPTED),
    (MissionItem.change_speed(0, 0.0), mavlink.MAV_MISSION_INVALID_PARAM2),
    (MissionItem.set_mode(0, 1, 4), mavlink.MAV_MISSION_ACCEPTED),
    (MissionItem.takeoff(0, -19.869, -43.965, 5.0), mavlink.MAV_MISSION_ACCEPTED),
    (MissionItem.loiter_time(0, -19.869, -43.965, 5.0, time_s=-2), mavlink.MAV_MISSION_INVALID_PARAM1),
    # non-positional commands: frame MISSION or a global frame, x/y unchecked
    (_wp(command=mavlink.MAV_CMD_DO_CHANGE_SPEED, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
         param1=1, param2=1, x=0, y=0, z=0), mavlink.MAV_MISSION_ACCEPTED),
    (_wp(command=mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH, frame=mavlink.MAV_FRAME_BODY_FRD),
     mavlink.MAV_MISSION_UNSUPPORTED_FRAME),
])
def test_mission_result(item, result):
    assert mission_result(item) == result
    problems = validate_item(item)
    assert (problems == []) == (result == mavlink.MAV_MISSION_ACCEPTED)
    if problems:
        assert problems[0].result == result and problems[0].message


def test_validate_lists_every_problem():
    probs = validate_item(_wp(frame=mavlink.MAV_FRAME_LOCAL_NED, x=10**10, z=1e6))
    assert [p.result for p in probs] == [mavlink.MAV_MISSION_UNSUPPORTED_FRAME,
                                         mavlink.MAV_MISSION_INVALID_PARAM5_X,
                                         mavlink.MAV_MISSION_INVALID_PARAM7]


def test_item_helpers_and_mavlink_message():
    it = MissionItem.waypoint(3, -19.8690123, -43.9650456, 12.5, hold=1.0, accept_radius=0.2)
    assert (it.x, it.y) == (-198690123, -439650456)
    assert it.lat_deg == pytest.approx(-19.8690123, abs=1e-12)
    assert it.lon_deg == pytest.approx(-43.9650456, abs=1e-12)
    assert it.positional and it.relative_alt and it.name == "WAYPOINT"
    assert "WAYPOINT" in it.describe()
    assert set(SUPPORTED_COMMANDS) == {16, 19, 20, 21, 22, 176, 178}
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    msg = it.to_msg(mav, 1, 1)
    back = MissionItem.from_msg(mavlink.MAVLink(None).decode(bytearray(msg.pack(mav))))
    assert back.x == it.x and back.y == it.y and back.seq == 3 and back.command == 16
    assert back.param2 == pytest.approx(0.2) and math.isnan(back.param4)
    with pytest.raises(Exception):
        it.seq = 5  # frozen
