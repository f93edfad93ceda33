"""SITL-link codec speed (issue 14): microseconds per 10 ms control period and side, against 30 us.

One period's traffic, as both the offline runner and the lockstep pair pass it
(averaged over 10 periods, one with a DGPS fix; a barometer reading in each):

- SITL -> AP: GPS_RAW_INT + HIL_GPS (every 10th), ATTITUDE, SCALED_PRESSURE, DEBUG_FLOAT_ARRAY "servo_load";
- AP -> SITL: POSITION_TARGET_LOCAL_NED + LOCAL_POSITION_NED + HIL_ACTUATOR_CONTROLS.

Each side's full codec work per period, what the goal counts:

- SITL side: the frame's messages from a SensorFrame (``sim_link.encode_sensor_frame``
  on :data:`wire.MESSAGES`), framed into one datagram (``WireCodec.pack``), and the
  answer's datagram decoded (``WireCodec.unpack``) into (t, u), reference and
  estimate (``SitlEndpoint.absorb``);
- AP side: the frame's datagram decoded back into a SensorFrame (``WireCodec.unpack``
  + ``AutopilotEndpoint.feed``), and the answer built from (t, u), reference and
  estimate (``AutopilotEndpoint.encode_answer``) and framed (``WireCodec.pack``).

The same work through pymavlink (``mav.*_encode`` objects, ``msg.pack(mav)``,
``parse_buffer``) is the baseline. Checked on the way: every datagram is
byte-identical to pymavlink's and pymavlink parses it with the values our
decoder gives. Also per stage (build, frame, parse, feed/absorb) and with
``send_truth`` (the "truth" array in every frame). The last line is one JSON object.
"""

from __future__ import annotations

import json
import math
import struct
import time
from types import SimpleNamespace

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from autopilot.endpoint import AutopilotEndpoint
from dynamics.params import load_vehicle
from mavlink_contract import sim_link
from mavlink_contract.geodesy import field_home
from mavlink_contract.gps import GpsFix
from mavlink_contract.wire import MESSAGES, FastEncoder
from sitl.endpoint import SitlEndpoint

GOAL_US = 30.0
PERIODS = 10     # one DGPS fix in every 10 control periods (10 Hz fixes, 100 Hz control)
HOME = field_home()


def _frames(rng: np.random.Generator, truth: bool) -> list[sim_link.SensorFrame]:
    frames = []
    for k in range(PERIODS):
        t = 12.0 + 0.01 * k
        fixes = ()
        if k == 0:
            fixes = (GpsFix(seq=120, t_validity=t - 0.05, t_available=t, time_usec=sim_link.usec(t - 0.05),
                            p_enu=tuple(rng.normal(0, 3, 3)), v_enu=tuple(rng.normal(0, 1, 3)),
                            lat_deg=HOME.lat_deg + rng.normal(0, 1e-5), lon_deg=HOME.lon_deg + rng.normal(0, 1e-5),
                            alt_m=HOME.alt_m + 10.0 + rng.normal(), h_acc_m=0.5, v_acc_m=0.8, vel_acc_m_s=0.05,
                            fix_type=4, satellites_visible=12),)
        frames.append(sim_link.SensorFrame.of(t=t, eta=rng.normal(0, 0.1, 3), omega_body=rng.normal(0, 0.3, 3),
                                           alpha=rng.normal(0, 0.1, 2), alpha_dot=rng.normal(0, 0.5, 2),
                                           gamma=rng.normal(0, 0.05, 2), gamma_dot=rng.normal(0, 0.2, 2),
                                           fixes=fixes, truth=rng.normal(size=20) if truth else None,
                                           pressure_hpa=float(913.0 + rng.normal(0, 0.1))))
    return frames


def _answers(rng: np.random.Generator) -> list[tuple]:
    """(t, u, the autopilot's reference and estimate) of each period."""
    return [(12.0 + 0.01 * k, np.array([8.0, 8.0, 0.0, 0.0]) + rng.normal(0, 0.3, 4),
             SimpleNamespace(pos=rng.normal(0, 2, 3), vel=rng.normal(0, 1, 3), psi=float(rng.normal())),
             rng.normal(0, 2, 20)) for k in range(PERIODS)]


def _per_period_us(fn, items, repeats: int = 40, rounds: int = 30) -> float:
    """Best-of-``repeats`` mean wall time of ``fn(item)`` over ``rounds`` passes through ``items``, us per item.

    Many short repeats: the best one is the one no other process preempted (the machine is shared).
    """
    for it in items:
        fn(it)
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(rounds):
            for it in items:
                fn(it)
        best = min(best, (time.perf_counter() - t0) / (rounds * len(items)))
    return best * 1e6


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return struct.pack("<d", a) == struct.pack("<d", b)
    if isinstance(a, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b


def _parser() -> mavlink.MAVLink:
    p = mavlink.MAVLink(None)
    p.robust_parsing = True
    return p


class _Pair:
    """The two endpoints and codecs of one link, around stubs of the vehicle and the autopilot core."""

    def __init__(self):
        params = load_vehicle()
        self.sitl_codec = sim_link.WireCodec(sim_link.SITL_SYSID, sim_link.SITL_COMPID)
        self.ap_codec = sim_link.WireCodec(1, 1)
        self.sitl = SitlEndpoint(SimpleNamespace(params=params))
        self.ap_core = SimpleNamespace(home=HOME, model=SimpleNamespace(params=params), gps_raw=None, ref=None,
                                       x_hat=np.zeros(20), armed=True)
        self.ap = AutopilotEndpoint(self.ap_core)

    def answer_msgs(self, a) -> list:
        t, u, ref, x_hat = a
        self.ap_core.ref, self.ap_core.x_hat = ref, x_hat
        return self.ap.encode_answer(t, u)


def bench(truth: bool) -> dict[str, float]:
    rng = np.random.default_rng(0)
    frames, answers = _frames(rng, truth), _answers(rng)
    items = list(range(PERIODS))
    pair = _Pair()
    sc, ac = pair.sitl_codec, pair.ap_codec
    # pymavlink: the same values as message objects, packed and parsed by pymavlink
    sitl_mav = mavlink.MAVLink(None, srcSystem=sim_link.SITL_SYSID, srcComponent=sim_link.SITL_COMPID)
    ap_mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    parser_ap, parser_sitl = _parser(), _parser()

    def py_answer(a):
        t, u, ref, x_hat = a
        return [sim_link.encode_position_target(ap_mav, t, ref.pos, ref.vel, ref.psi),
                sim_link.encode_local_position(ap_mav, t, x_hat[:3], x_hat[10:13]),
                sim_link.encode_actuators(ap_mav, t, u, pair.ap.scale)]

    # the check, on packets numbered as pymavlink's msg.pack(mav) numbers them (all seq 0): pymavlink's bytes,
    # and pymavlink reads the values we read
    enc_sitl = FastEncoder(sim_link.SITL_SYSID, sim_link.SITL_COMPID, advance_seq=False)
    enc_ap = FastEncoder(1, 1, advance_seq=False)
    frame_dgrams = [enc_sitl.pack_many(sim_link.encode_sensor_frame(MESSAGES, f)) for f in frames]
    answer_dgrams = [enc_ap.pack_many(pair.answer_msgs(a)) for a in answers]
    for dgrams, objs, mav in ((frame_dgrams, [sim_link.encode_sensor_frame(sitl_mav, f) for f in frames], sitl_mav),
                              (answer_dgrams, [py_answer(a) for a in answers], ap_mav)):
        assert all(d == b"".join(m.pack(mav) for m in ms) for d, ms in zip(dgrams, objs)), "bytes differ"
        for d in dgrams:
            ours, ref = sc.unpack(d), _parser().parse_buffer(bytearray(d))
            assert [m.get_type() for m in ours] == [m.get_type() for m in ref]
            assert all(_same(getattr(a, f), getattr(b, f)) for a, b in zip(ours, ref) for f in b.get_fieldnames())
    py_frames = [b"".join(m.pack(sitl_mav) for m in sim_link.encode_sensor_frame(sitl_mav, f)) for f in frames]
    py_answers = [b"".join(m.pack(ap_mav) for m in py_answer(a)) for a in answers]

    def sitl_encode(k):
        return sc.pack(sim_link.encode_sensor_frame(MESSAGES, frames[k]))

    def sitl_decode(k):
        absorb = pair.sitl.absorb
        return [absorb(m) for m in sc.unpack(answer_dgrams[k])]

    def ap_decode(k):
        feed = pair.ap.feed
        return [feed(m) for m in ac.unpack(frame_dgrams[k])]

    def ap_encode(k):
        return ac.pack(pair.answer_msgs(answers[k]))

    def py_sitl(k):
        d = b"".join([m.pack(sitl_mav) for m in sim_link.encode_sensor_frame(sitl_mav, frames[k])])
        return d, [pair.sitl.absorb(m) for m in parser_sitl.parse_buffer(bytearray(py_answers[k]))]

    def py_ap(k):
        out = [pair.ap.feed(m) for m in parser_ap.parse_buffer(bytearray(py_frames[k]))]
        return out, b"".join([m.pack(ap_mav) for m in py_answer(answers[k])])

    got = [f for k in items for f in ap_decode(k) if f is not None]
    assert len(got) == PERIODS and all(r is not None for k in items for r in sitl_decode(k)[-1:])
    out = {"sitl_msgs": sum(len(sc.unpack(d)) for d in frame_dgrams) / PERIODS,
           "sitl_bytes": sum(map(len, frame_dgrams)) / PERIODS,
           "ap_msgs": sum(len(ac.unpack(d)) for d in answer_dgrams) / PERIODS,
           "ap_bytes": sum(map(len, answer_dgrams)) / PERIODS}
    out["sitl_encode_us"] = _per_period_us(sitl_encode, items)
    out["sitl_decode_us"] = _per_period_us(sitl_decode, items)
    out["ap_decode_us"] = _per_period_us(ap_decode, items)
    out["ap_encode_us"] = _per_period_us(ap_encode, items)
    out["sitl_build_us"] = _per_period_us(lambda k: sim_link.encode_sensor_frame(MESSAGES, frames[k]), items)
    out["sitl_parse_us"] = _per_period_us(lambda k: sc.unpack(answer_dgrams[k]), items)
    out["ap_parse_us"] = _per_period_us(lambda k: ac.unpack(frame_dgrams[k]), items)
    out["ap_build_us"] = _per_period_us(lambda k: pair.answer_msgs(answers[k]), items)
    out["sitl_side_us"] = out["sitl_encode_us"] + out["sitl_decode_us"]
    out["ap_side_us"] = out["ap_decode_us"] + out["ap_encode_us"]
    out["pymavlink_sitl_side_us"] = _per_period_us(py_sitl, items, repeats=15)
    out["pymavlink_ap_side_us"] = _per_period_us(py_ap, items, repeats=15)
    return out


def main() -> None:
    res = {"plain": bench(truth=False), "truth": bench(truth=True)}
    for name, r in res.items():
        print(f"{name}: SITL->AP {r['sitl_msgs']:.1f} msgs {r['sitl_bytes']:.0f} B, "
              f"AP->SITL {r['ap_msgs']:.1f} msgs {r['ap_bytes']:.0f} B per period")
        print(f"  SITL side {r['sitl_side_us']:5.1f} us = frame out {r['sitl_encode_us']:4.1f} "
              f"(build {r['sitl_build_us']:4.1f}) + answer in {r['sitl_decode_us']:4.1f} "
              f"(parse {r['sitl_parse_us']:4.1f}) | pymavlink {r['pymavlink_sitl_side_us']:5.1f} us")
        print(f"  AP side   {r['ap_side_us']:5.1f} us = frame in {r['ap_decode_us']:4.1f} "
              f"(parse {r['ap_parse_us']:4.1f}) + answer out {r['ap_encode_us']:4.1f} "
              f"(build {r['ap_build_us']:4.1f}) | pymavlink {r['pymavlink_ap_side_us']:5.1f} us")
    worst = max(r[k] for r in res.values() for k in ("sitl_side_us", "ap_side_us"))
    ok = worst <= GOAL_US
    print(f"per-side codec per control period (encode + decode, with building and reading the values): "
          f"worst {worst:.1f} us; goal <= {GOAL_US:.0f} us: {'met' if ok else 'NOT met'}")
    print(json.dumps({"bench": "codec", "goal_us": GOAL_US, "goal_met": ok, "worst_side_us": round(worst, 2),
                      **{f"{name}_{k}": round(v, 2) for name, r in res.items() for k, v in r.items()}}))


if __name__ == "__main__":
    main()
