"""SITL-link codec speed (issue 14): microseconds per 10 ms control period, pymavlink vs mavlink_contract.wire.

One period's traffic, as the offline runner passes it (averaged over 10
periods, one with a DGPS fix):

- SITL -> AP: ATTITUDE + DEBUG_FLOAT_ARRAY "servo_load", + GPS_RAW_INT + HIL_GPS every 10th;
- AP -> SITL: POSITION_TARGET_LOCAL_NED + LOCAL_POSITION_NED + HIL_ACTUATOR_CONTROLS.

For each direction: ``pack`` (message objects -> datagram: pymavlink
``msg.pack(mav)`` vs ``FastEncoder.pack_many``), ``parse`` (datagram ->
message objects: pymavlink ``parse_buffer`` vs ``FastDecoder.parse``),
``build`` (sim_link's ``encode_*`` making the pymavlink objects) and
``direct`` (sim_link's ``encode_*`` with ``FastEncoder.packets``: values ->
bytes, no objects). Also the CRC alone, fastcrc vs pymavlink's pure-Python
x25crc, and the fast codec with the pure-Python CRC (what a machine without
fastcrc would get). Goal: fast pack and fast parse <= 30 us per period each.
The last line is one JSON object.
"""

from __future__ import annotations

import json
import math
import time

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from mavlink_contract import sim_link, wire
from mavlink_contract.gps import GpsFix
from mavlink_contract.wire import FastDecoder, FastEncoder

GOAL_US = 30.0
PERIODS = 10     # one DGPS fix in every 10 control periods (10 Hz fixes, 100 Hz control)


def _frames(rng: np.random.Generator) -> list[sim_link.SensorFrame]:
    frames = []
    for k in range(PERIODS):
        t = 12.0 + 0.01 * k
        fixes = ()
        if k == 0:
            fixes = (GpsFix(seq=120, t_validity=t - 0.05, t_available=t, time_usec=sim_link.usec(t - 0.05),
                            p_enu=tuple(rng.normal(0, 3, 3)), v_enu=tuple(rng.normal(0, 1, 3)),
                            lat_deg=-19.8699 + rng.normal(0, 1e-5), lon_deg=-43.9606 + rng.normal(0, 1e-5),
                            alt_m=850.0 + rng.normal(), h_acc_m=0.5, v_acc_m=0.8, vel_acc_m_s=0.05, fix_type=4,
                            satellites_visible=12),)
        frames.append(sim_link.SensorFrame(t=t, eta=rng.normal(0, 0.1, 3), omega_body=rng.normal(0, 0.3, 3),
                                           alpha=rng.normal(0, 0.1, 2), alpha_dot=rng.normal(0, 0.5, 2),
                                           gamma=rng.normal(0, 0.05, 2), gamma_dot=rng.normal(0, 0.2, 2),
                                           fixes=fixes))
    return frames


def _answers(rng: np.random.Generator) -> list[tuple]:
    scale = sim_link.ActuatorScale()
    return [(12.0 + 0.01 * k, rng.normal(0, 2, 3), rng.normal(0, 1, 3), float(rng.normal()), rng.normal(0, 2, 3),
             rng.normal(0, 1, 3), np.array([8.0, 8.0, 0.0, 0.0]) + rng.normal(0, 0.3, 4), scale)
            for k in range(PERIODS)]


def _answer_msgs(mav, a) -> list:
    t, ref_p, ref_v, psi, est_p, est_v, u, scale = a
    return [sim_link.encode_position_target(mav, t, ref_p, ref_v, psi),
            sim_link.encode_local_position(mav, t, est_p, est_v), sim_link.encode_actuators(mav, t, u, scale)]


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


def _slow_crc16(data, extra: bytes) -> int:
    crc = mavlink._x25crc_slow(bytes(data))
    crc.accumulate(extra)
    return crc.crc


def bench_direction(name: str, build, direct, sysid: int, compid: int) -> dict[str, float]:
    """Costs of one direction; ``build(mav, item)`` -> message objects, ``direct(packets, item)`` -> bytes list."""
    items = list(range(PERIODS))
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    enc, dec = FastEncoder(sysid, compid, advance_seq=False), FastDecoder()
    msgs = [build(mav, k) for k in items]
    datagrams = [b"".join(m.pack(mav) for m in ms) for ms in msgs]
    assert all(enc.pack_many(ms) == d for ms, d in zip(msgs, datagrams)), "FastEncoder bytes differ from pymavlink's"
    assert all(b"".join(direct(enc.packets, k)) == d for k, d in zip(items, datagrams)), "direct bytes differ"
    out = {
        "n_msgs": sum(len(m) for m in msgs) / PERIODS,
        "bytes": sum(len(d) for d in datagrams) / PERIODS,
        "build_us": _per_period_us(lambda k: build(mav, k), items),
        "pymavlink_pack_us": _per_period_us(lambda k: b"".join([m.pack(mav) for m in msgs[k]]), items),
        "pymavlink_parse_us": _per_period_us(lambda k: parser.parse_buffer(bytearray(datagrams[k])), items),
        "fast_pack_us": _per_period_us(lambda k: enc.pack_many(msgs[k]), items),
        "fast_direct_us": _per_period_us(lambda k: b"".join(direct(enc.packets, k)), items),
        "fast_parse_us": _per_period_us(lambda k: dec.parse(datagrams[k]), items),
    }
    packets = [FastDecoder().parse(d) for d in datagrams]
    crc_inputs = [(bytes(m.get_msgbuf()[1:-2]), bytes([m.crc_extra])) for ms in packets for m in ms]
    out["crc_fastcrc_us"] = _per_period_us(lambda _: [wire.crc16(b, e) for b, e in crc_inputs], [0]) / PERIODS
    out["crc_python_us"] = _per_period_us(lambda _: [_slow_crc16(b, e) for b, e in crc_inputs], [0],
                                          rounds=3) / PERIODS
    fast_crc = wire.crc16
    try:
        wire.crc16 = _slow_crc16
        out["fast_pack_python_crc_us"] = _per_period_us(lambda k: enc.pack_many(msgs[k]), items, rounds=3)
        out["fast_parse_python_crc_us"] = _per_period_us(lambda k: dec.parse(datagrams[k]), items, rounds=3)
    finally:
        wire.crc16 = fast_crc
    assert dec.rejected == 0
    print(f"{name}: {out['n_msgs']:.1f} msgs, {out['bytes']:.0f} B per period")
    print(f"  pack   pymavlink {out['pymavlink_pack_us']:6.1f} us | fast {out['fast_pack_us']:5.1f} us "
          f"(python CRC {out['fast_pack_python_crc_us']:5.1f} us)")
    print(f"  parse  pymavlink {out['pymavlink_parse_us']:6.1f} us | fast {out['fast_parse_us']:5.1f} us "
          f"(python CRC {out['fast_parse_python_crc_us']:5.1f} us)")
    print(f"  sim_link encode_*: to pymavlink objects {out['build_us']:6.1f} us | straight to bytes "
          f"(FastEncoder.packets) {out['fast_direct_us']:5.1f} us")
    print(f"  CRC alone: fastcrc {out['crc_fastcrc_us']:.2f} us | pure Python {out['crc_python_us']:.1f} us")
    return out


def main() -> None:
    rng = np.random.default_rng(0)
    frames, answers = _frames(rng), _answers(rng)
    sitl = bench_direction("SITL->AP", lambda mav, k: sim_link.encode_sensor_frame(mav, frames[k]),
                           lambda pk, k: sim_link.encode_sensor_frame(pk, frames[k]),
                           sim_link.SITL_SYSID, sim_link.SITL_COMPID)
    ap = bench_direction("AP->SITL", lambda mav, k: _answer_msgs(mav, answers[k]),
                         lambda pk, k: _answer_msgs(pk, answers[k]), 1, 1)
    worst = max(r[k] for r in (sitl, ap) for k in ("fast_pack_us", "fast_parse_us"))
    ok = worst <= GOAL_US
    py = sum(r["pymavlink_pack_us"] + r["pymavlink_parse_us"] for r in (sitl, ap))
    fast = sum(r["fast_pack_us"] + r["fast_parse_us"] for r in (sitl, ap))
    print(f"codec per control period, both directions: pymavlink {py:.1f} us, fast {fast:.1f} us "
          f"({py / fast:.1f}x); goal fast pack and parse <= {GOAL_US:.0f} us each: {'met' if ok else 'NOT met'} "
          f"(worst {worst:.1f} us)")
    print(json.dumps({"bench": "codec", "goal_us": GOAL_US, "goal_met": ok, "pymavlink_total_us": round(py, 2),
                      "fast_total_us": round(fast, 2),
                      **{f"{side}_{k}": round(v, 2) for side, r in (("sitl", sitl), ("ap", ap))
                         for k, v in r.items()}}))


if __name__ == "__main__":
    main()
