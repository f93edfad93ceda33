"""mavlink_contract.wire: the thin SITL-link codec against pymavlink, byte for byte and value for value."""

import io
import math
import random
import struct
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from mavlink_contract import sim_link
from mavlink_contract.geodesy import Home
from mavlink_contract.gps import GpsFix
from mavlink_contract.wire import (MESSAGES, Encoded, FastDecoder, FastEncoder, LightDecoder, LightMessage,
                                   PayloadLink)

SITL_LINK = ("ATTITUDE", "DEBUG_FLOAT_ARRAY", "GPS_RAW_INT", "HIL_GPS", "HIL_ACTUATOR_CONTROLS",
             "POSITION_TARGET_LOCAL_NED", "LOCAL_POSITION_NED", "HEARTBEAT", "STATUSTEXT")
INT_RANGE = {"uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 65535), "int16_t": (-32768, 32767),
             "uint32_t": (0, 2**32 - 1), "int32_t": (-2**31, 2**31 - 1), "uint64_t": (0, 2**64 - 1),
             "int64_t": (-2**63, 2**63 - 1)}
SPECIAL_FLOATS = (0.0, -0.0, math.nan, -math.nan, math.inf, -math.inf, 3.4028234663852886e38, 1.401298464324817e-45)


def _cls(name):
    return getattr(mavlink, f"MAVLink_{name.lower()}_message")


def _value(rng: random.Random, ftype: str):
    if ftype in INT_RANGE:
        lo, hi = INT_RANGE[ftype]
        return rng.choice((lo, hi, 0, rng.randint(lo, hi)))
    if rng.random() < 0.4:
        return rng.choice(SPECIAL_FLOATS)
    return rng.uniform(-1e4, 1e4) if ftype == "float" else rng.uniform(-1e300, 1e300)


def _args(cls, rng: random.Random, zeros: bool = False) -> list:
    """Constructor arguments of ``cls``: random, limit and special values, or all zeros (full truncation)."""
    alen = dict(zip(cls.ordered_fieldnames, cls.array_lengths))
    out = []
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes):
        n = alen[name]
        if ftype == "char":
            out.append(b"" if zeros else bytes(rng.randint(1, 255) for _ in range(rng.randint(0, max(n, 1)))))
        elif n:
            tail = rng.randint(0, n)   # trailing zeros, truncated on the wire
            out.append([0] * n if zeros else [_value(rng, ftype) for _ in range(tail)] + [0] * (n - tail))
        else:
            out.append(0 if zeros else _value(rng, ftype))
    return out


def _same(a, b) -> bool:
    """Equal values, floats bit for bit (NaN included), ints and bytes by type too."""
    if isinstance(a, float) and isinstance(b, float):
        return struct.pack("<d", a) == struct.pack("<d", b)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return type(a) is type(b) and a == b


def _has_nan(msg) -> bool:
    values = [getattr(msg, f) for f in msg.get_fieldnames()]
    return any(isinstance(x, float) and math.isnan(x) for v in values for x in (v if isinstance(v, list) else [v]))


def _same_message(ref, got) -> bool:
    """pymavlink's decode and ours: the same class and the same __dict__ (the header's compared field by field)."""
    if type(ref) is not type(got) or set(ref.__dict__) != set(got.__dict__):
        return False
    if ref._header.__dict__ != got._header.__dict__:
        return False
    return all(_same(v, got.__dict__[k]) for k, v in ref.__dict__.items() if k != "_header")


def _parser():
    p = mavlink.MAVLink(None)
    p.robust_parsing = True
    return p


def _f32(x):
    return struct.unpack("<f", struct.pack("<f", x))[0]


# ---------------------------------------------------------------------------- encoder

@pytest.mark.parametrize("name", SITL_LINK)
def test_sitl_link_bytes_identical_to_pymavlink(name):
    cls, rng = _cls(name), random.Random(name)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=25)
    enc = FastEncoder(1, 25, advance_seq=False)
    packer = enc.packer(name)
    for k in range(300):
        args = _args(cls, rng, zeros=(k % 25 == 0))
        msg = cls(*args)
        ref = msg.pack(mav)
        assert enc.pack(msg) == ref
        assert packer(*args) == ref
        assert getattr(enc.packets, f"{name.lower()}_encode")(*args) == ref
    assert enc.seq == 0


def test_zero_payload_truncated_to_one_byte():
    mav = mavlink.MAVLink(None, srcSystem=3, srcComponent=4)
    msg = mav.attitude_encode(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    packet = FastEncoder(3, 4, advance_seq=False).pack(msg)
    assert packet == msg.pack(mav)
    assert len(packet) == 10 + 1 + 2 and packet[1] == 1        # MAVLink 2 keeps one payload byte
    # -0.0 is not a zero byte pattern: nothing truncated after the sign bit
    neg = mav.attitude_encode(0, 0.0, 0.0, 0.0, 0.0, 0.0, -0.0)
    assert FastEncoder(3, 4, advance_seq=False).pack(neg)[1] == 28


def test_sequence_numbers_as_mavlink_send():
    """advance_seq: the bytes mav.send writes (seq wraps at 256); pack_many numbers its packets in order."""
    out = io.BytesIO()
    mav = mavlink.MAVLink(out, srcSystem=1, srcComponent=1)
    enc = FastEncoder(1, 1)
    rng = random.Random(7)
    msgs = [_cls(SITL_LINK[k % len(SITL_LINK)])(*_args(_cls(SITL_LINK[k % len(SITL_LINK)]), rng)) for k in range(600)]
    for m in msgs:
        mav.send(m)
    assert enc.pack_many(msgs) == out.getvalue()
    assert enc.seq == mav.seq == 600 % 256
    assert FastEncoder(1, 1, seq=255).pack(msgs[0])[4] == 255


def test_all_common_messages_generic():
    """Every common-dialect message: same bytes as pymavlink, and our decode has pymavlink's __dict__; the light
    decoder's fields are pymavlink's (the messages whose last wire field is a float array among them, which it
    reads from the bytes that came)."""
    rng = random.Random(2014)
    mav = mavlink.MAVLink(None, srcSystem=250, srcComponent=190)
    enc, dec, light, parser = FastEncoder(250, 190, advance_seq=False), FastDecoder(), LightDecoder(), _parser()
    for cls in mavlink.mavlink_map.values():
        for k in range(4):
            args = _args(cls, rng, zeros=(k == 0))
            msg = cls(*args)
            ref = msg.pack(mav)
            assert enc.pack(msg) == ref, cls.msgname
            assert enc.packer(cls)(*args) == ref, cls.msgname
            (want,) = parser.parse_buffer(bytearray(ref))
            (got,) = dec.parse(ref)
            assert _same_message(want, got), cls.msgname
            (light_got,) = light.parse(ref)
            assert all(_same(getattr(light_got, f), getattr(want, f)) for f in cls.fieldnames), cls.msgname
    assert dec.rejected == 0 and dec.accepted == 4 * len(mavlink.mavlink_map)
    assert light.rejected == 0 and light.accepted == 4 * len(mavlink.mavlink_map)


def test_encoder_errors_match_pymavlink():
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    enc = FastEncoder(1, 1)
    too_big = mav.heartbeat_encode(256, 0, 0, 0, 0, 3)          # uint8_t type
    with pytest.raises(struct.error):
        too_big.pack(mav)
    with pytest.raises(struct.error):
        enc.pack(too_big)
    with pytest.raises(ValueError, match="sysid 256"):
        FastEncoder(256, 1)
    with pytest.raises(AttributeError, match="NOT_A_MESSAGE"):
        enc.packets.not_a_message_encode(1)


# ---------------------------------------------------------------------------- decoder

@pytest.mark.parametrize("name", SITL_LINK)
def test_pymavlink_and_fast_decoder_read_the_same_values(name):
    """FastEncoder's bytes parse in pymavlink to the values sent (float32 rounded); FastDecoder agrees exactly."""
    cls, rng = _cls(name), random.Random(name + "decode")
    enc, dec, parser = FastEncoder(1, 25), FastDecoder(), _parser()
    for k in range(200):
        args = _args(cls, rng, zeros=(k % 20 == 0))
        packet = enc.pack(cls(*args))
        (ref,) = parser.parse_buffer(bytearray(packet))
        (got,) = dec.parse(packet)
        assert _same_message(ref, got)
        if not _has_nan(ref):
            assert ref == got                # pymavlink's own __eq__: type, crc, seq, ids, fields
        assert got.get_type() == name and got.get_fieldnames() == cls.fieldnames
        assert (got.get_srcSystem(), got.get_srcComponent(), got.get_seq()) == (1, 25, k % 256)
        for field, ftype, sent in zip(cls.fieldnames, cls.fieldtypes, args):
            value = getattr(got, field)
            if ftype == "char":
                assert getattr(got, f"_{field}_raw") == sent.rstrip(b"\x00")
            elif ftype == "float":
                sent_f32 = [_f32(v) for v in sent] if isinstance(sent, list) else _f32(sent)
                assert _same(value, sent_f32) or (isinstance(sent, float) and math.isnan(sent) and math.isnan(value))
            elif ftype != "double":
                assert value == sent
    assert dec.rejected == 0


def test_decoded_messages_serve_the_link():
    """What sim_link and the GPS forwarding read: attributes, get_fieldnames, to_dict."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=25)
    raw = mav.gps_raw_int_encode(1234567, 4, -198699000, -439606000, 850123, 65535, 65535, 120, 9000, 12,
                                 850123, 500, 800, 50, 0, 0)
    (ref,) = _parser().parse_buffer(bytearray(raw.pack(mav)))
    (got,) = FastDecoder().parse(FastEncoder(1, 25).pack(raw))
    assert {f: getattr(got, f) for f in got.get_fieldnames()} == {f: getattr(ref, f) for f in ref.get_fieldnames()}
    assert got.to_dict() == ref.to_dict() and got.lat == -198699000 and got.h_acc == 500
    text = mav.statustext_encode(mavlink.MAV_SEVERITY_CRITICAL, b"crash: load hit the ground")
    (st,) = FastDecoder().parse(FastEncoder(1, 25).pack(text))
    assert st.text == "crash: load hit the ground" and st.severity == 2 and str(st) == str(text)


def test_sim_link_frames_through_the_fast_path():
    """sim_link's encode_* with FastEncoder.packets give pymavlink's datagram; FastDecoder feeds the frame decoder."""
    rng = np.random.default_rng(3)
    t = 4.56
    fix = GpsFix(seq=45, t_validity=4.5, t_available=t, time_usec=4_500_000, p_enu=(1.0, 2.0, 3.0),
                 v_enu=(0.5, -0.2, 0.1), lat_deg=-19.8699, lon_deg=-43.9606, alt_m=852.5, h_acc_m=0.5,
                 v_acc_m=0.8, vel_acc_m_s=0.05, fix_type=4, satellites_visible=12)
    frame = sim_link.SensorFrame.of(t=t, eta=rng.normal(0, 0.1, 3), omega_body=rng.normal(0, 0.3, 3),
                                 alpha=rng.normal(0, 0.1, 2), alpha_dot=rng.normal(0, 0.5, 2),
                                 gamma=rng.normal(0, 0.05, 2), gamma_dot=rng.normal(0, 0.2, 2), fixes=(fix,),
                                 truth=rng.normal(size=20))
    mav = mavlink.MAVLink(None, srcSystem=sim_link.SITL_SYSID, srcComponent=sim_link.SITL_COMPID)
    enc = FastEncoder(sim_link.SITL_SYSID, sim_link.SITL_COMPID, advance_seq=False)
    ref = b"".join(m.pack(mav) for m in sim_link.encode_sensor_frame(mav, frame))
    packets = sim_link.encode_sensor_frame(enc.packets, frame)
    assert all(isinstance(p, bytes) for p in packets) and len(packets) == 5
    assert b"".join(packets) == ref
    scale = sim_link.ActuatorScale()
    u = np.array([8.1, 7.9, 0.12, -0.3])
    answer = [sim_link.encode_position_target(mav, t, [1.0, 2.0, 3.0], [0.1, 0.2, 0.3], 0.4),
              sim_link.encode_local_position(mav, t, [1.1, 2.1, 3.1], [0.0, 0.1, 0.2]),
              sim_link.encode_actuators(mav, t, u, scale)]
    assert b"".join(m.pack(mav) for m in answer) == b"".join(
        [sim_link.encode_position_target(enc.packets, t, [1.0, 2.0, 3.0], [0.1, 0.2, 0.3], 0.4),
         sim_link.encode_local_position(enc.packets, t, [1.1, 2.1, 3.1], [0.0, 0.1, 0.2]),
         sim_link.encode_actuators(enc.packets, t, u, scale)])
    # the frame decodes the same from pymavlink's parse and from ours
    frames = []
    for msgs in (_parser().parse_buffer(bytearray(ref)), FastDecoder().parse(ref)):
        decoder = sim_link.SensorFrameDecoder(Home(-19.8699, -43.9606, 850.0))
        frames.append([f for f in map(decoder.feed, msgs) if f is not None])
    (a,), (b,) = frames
    assert a.t == b.t == t and len(a.fixes) == len(b.fixes) == 1
    for attr in ("eta", "omega_body", "alpha", "alpha_dot", "gamma", "gamma_dot", "truth"):
        assert np.array_equal(getattr(a, attr), getattr(b, attr))
    assert a.fixes == b.fixes
    t_b, u_b = sim_link.decode_actuators(FastDecoder().parse(enc.packets.hil_actuator_controls_encode(
        sim_link.usec(t), [float(x) for x in u / [17.0, 17.0, 1.0, 1.0]] + [0.0] * 12, 128, 0))[0], scale)
    assert t_b == t and np.allclose(u_b, u, rtol=1e-6)


def test_several_messages_garbage_and_bad_packets_in_one_buffer():
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=25)
    enc = FastEncoder(1, 25)
    a = enc.pack(mav.attitude_encode(10, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6))
    b = enc.pack(mav.heartbeat_encode(0, 8, 0, 0, 0, 3))
    c = enc.pack(mav.local_position_ned_encode(10, 1.0, 2.0, -3.0, 0.0, 0.0, 0.0))
    bad_crc = bytearray(c)
    bad_crc[-1] ^= 0x01
    dec = FastDecoder()
    msgs = dec.parse(b"\x00\x11junk" + a + b"\xfd\x05" + b + bytes(bad_crc) + c + b"\xfe")
    assert [m.get_type() for m in msgs] == ["ATTITUDE", "HEARTBEAT", "LOCAL_POSITION_NED"]
    assert [m.get_seq() for m in msgs] == [0, 1, 2]
    # junk prefix, the cut "\xfd\x05" packet, the bad CRC, the lone trailing "\xfe": four stretches
    assert dec.rejected == 4 and dec.accepted == 3
    assert dec.parse(b"") == [] and dec.rejected == 4
    assert [m.get_type() for m in dec.parse(memoryview(bytearray(b + c)))] == ["HEARTBEAT", "LOCAL_POSITION_NED"]


def test_unknown_id_bad_flags_v1_and_signed_packets():
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    enc = FastEncoder(1, 1)
    dec = FastDecoder()
    # an id the common dialect lacks, with a valid CRC for some crc_extra: dropped (pymavlink: MAVLink_unknown)
    body = struct.pack("<BBBBBBHB", 4, 0, 0, 0, 1, 1, 0xCDEF, 0xAB) + b"\x01\x02\x03\x04"
    unknown = b"\xfd" + body + struct.pack("<H", mavlink.x25crc(body + b"\x11").crc)
    assert _parser().parse_buffer(bytearray(unknown))[0].get_type() == "UNKNOWN_11259375"
    assert dec.parse(unknown) == [] and dec.rejected == 1
    # a longer payload than this dialect knows (a newer extension field): cut to the known size, as pymavlink does
    payload = struct.pack("<Iffffff", 77, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6) + b"\x01\x02\x03\x04"
    body = struct.pack("<BBBBBBHB", len(payload), 0, 0, 3, 1, 1, mavlink.MAVLINK_MSG_ID_ATTITUDE, 0) + payload
    longer = b"\xfd" + body + struct.pack("<H", mavlink.x25crc(body + bytes([39])).crc)
    (ref,), (got,) = _parser().parse_buffer(bytearray(longer)), dec.parse(longer)
    assert _same_message(ref, got) and got.time_boot_ms == 77 and got.yawspeed == _f32(0.6)
    # incompatibility flags other than "signed": pymavlink refuses them too
    hb = bytearray(enc.pack(mav.heartbeat_encode(0, 8, 0, 0, 0, 3)))
    hb[2] = 0x02
    assert dec.parse(bytes(hb)) == [] and dec.rejected == 2
    # v1 and signed packets decode as pymavlink's parser (without a key) decodes them
    v1 = mav.attitude_encode(5, 0.5, -0.5, 1.0, 0.0, 0.0, 0.25).pack(mav, force_mavlink1=True)
    signer = mavlink.MAVLink(None, srcSystem=9, srcComponent=1)
    signer.signing.secret_key = bytes(range(32))
    signer.signing.sign_outgoing = True
    signer.signing.timestamp = 123456789
    signed = signer.hil_actuator_controls_encode(10_000, [0.5] * 16, 128, 0).pack(signer)
    assert signed[2] == mavlink.MAVLINK_IFLAG_SIGNED and len(signed) == 10 + signed[1] + 2 + 13
    for packet in (v1, signed, v1 + signed):
        refs = _parser().parse_buffer(bytearray(packet))
        gots = dec.parse(packet)
        assert len(gots) == len(refs) >= 1 and all(_same_message(r, g) for r, g in zip(refs, gots))
    assert dec.rejected == 2


def _datagram(n: int, seed: int) -> tuple[bytes, list[bytes]]:
    rng = random.Random(seed)
    enc = FastEncoder(1, 25)
    packets = [enc.pack(_cls(SITL_LINK[k % len(SITL_LINK)])(*_args(_cls(SITL_LINK[k % len(SITL_LINK)]), rng)))
               for k in range(n)]
    return b"".join(packets), packets


def test_fuzz_random_bytes_never_raise():
    rng = random.Random(99)
    dec = FastDecoder()
    for k in range(3000):
        blob = bytes(rng.randrange(256) for _ in range(rng.randint(0, 300)))
        if k % 3 == 0:      # start bytes make the decoder try (and fail) packets
            blob = b"\xfd" + blob
        if k % 3 == 1:
            blob = b"\xfe" + blob
        before = dec.rejected
        assert dec.parse(blob) == []
        assert dec.rejected > before or blob == b""
    assert dec.accepted == 0


def test_fuzz_bit_flips_drop_only_the_hit_packet():
    """Any single bit flip: the hit packet is dropped and counted (CRC-16 catches every 1-bit error), the rest decode.

    A flipped length byte does not swallow the packets behind it: the failed packet's bytes are searched again.
    """
    data, packets = _datagram(6, seed=5)
    starts = np.cumsum([0] + [len(p) for p in packets])
    lost_by_pymavlink = 0
    for bit in range(8 * len(data)):
        hit = int(np.searchsorted(starts, bit // 8, side="right")) - 1
        flipped = bytearray(data)
        flipped[bit // 8] ^= 1 << (bit % 8)
        dec = FastDecoder()
        got = [m.get_msgbuf() for m in dec.parse(bytes(flipped))]
        assert got == [bytearray(p) for k, p in enumerate(packets) if k != hit], bit
        assert 1 <= dec.rejected <= 2, bit       # the bad packet, and the bytes a shortened length leaves behind
        ref = {bytes(m.get_msgbuf()) for m in _parser().parse_buffer(bytearray(flipped)) or []}
        lost_by_pymavlink += sum(p not in ref for k, p in enumerate(packets) if k != hit)
    assert lost_by_pymavlink > 0      # pymavlink skips the claimed length of a bad packet: good ones go with it


def test_fuzz_truncations_keep_the_whole_packets():
    data, packets = _datagram(5, seed=6)
    ends = set(np.cumsum([len(p) for p in packets]).tolist())
    for cut in range(len(data)):
        dec = FastDecoder()
        got = dec.parse(data[:cut])
        whole = [p for p, end in zip(packets, np.cumsum([len(p) for p in packets])) if end <= cut]
        assert [bytes(m.get_msgbuf()) for m in got] == whole, cut
        assert dec.rejected == (0 if cut in ends or cut == 0 else 1), cut


def test_fast_codec_beats_pymavlink_on_a_control_period():
    """One SITL->AP period (ATTITUDE + servo_load) and one AP->SITL answer, packed and parsed.

    Measured on the shared 2-core machine (best of 15): pack 2.1-4.2x faster (typically 4x), parse 2.2-2.7x;
    asserted 1.5x, the margin for a loaded machine.
    """
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=25)
    msgs = [mav.attitude_encode(12340, 0.01, -0.02, 1.5, 0.1, -0.1, 0.05),
            mav.debug_float_array_encode(12_340_000, b"servo_load", 1, [0.01, 0.02, 0.1, -0.1, 0.03, -0.02, 0.2,
                                                                        0.1, 12.34] + [0.0] * 49),
            mav.position_target_local_ned_encode(12340, 1, 0b110000111000, 1.0, 2.0, -3.0, 0.1, 0.2, 0.0,
                                                 0.0, 0.0, 0.0, 1.2, 0.0),
            mav.local_position_ned_encode(12340, 1.01, 2.02, -2.98, 0.11, 0.19, 0.01),
            mav.hil_actuator_controls_encode(12_340_000, [0.47, 0.48, 0.1, -0.1] + [0.0] * 12, 128, 0)]
    enc, dec, parser = FastEncoder(1, 25, advance_seq=False), FastDecoder(), _parser()
    data = b"".join(m.pack(mav) for m in msgs)

    def best(fn, n=200, repeats=15):
        out = math.inf
        for _ in range(repeats):
            t0 = time.perf_counter()
            for _ in range(n):
                fn()
            out = min(out, time.perf_counter() - t0)
        return out

    assert enc.pack_many(msgs) == data and len(dec.parse(data)) == 5
    assert best(lambda: b"".join([m.pack(mav) for m in msgs])) > 1.5 * best(lambda: enc.pack_many(msgs))
    assert best(lambda: parser.parse_buffer(bytearray(data))) > 1.5 * best(lambda: dec.parse(data))


# ---------------------------------------------------------------------------- the thin path: Encoded and light messages

def _repacked(msg) -> bytes:
    """A light message packed again with its own header's ids and sequence number."""
    return FastEncoder(msg.get_srcSystem(), msg.get_srcComponent(), seq=msg.get_seq()).pack(msg)


@pytest.mark.parametrize("name", SITL_LINK)
def test_encoded_payloads_frame_to_pymavlinks_bytes(name):
    """MESSAGES.<name>_encode(...) framed by FastEncoder: pymavlink's packet of the same arguments."""
    cls, rng = _cls(name), random.Random(name + "encoded")
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=25)
    enc = FastEncoder(1, 25, advance_seq=False)
    make = getattr(MESSAGES, f"{name.lower()}_encode")
    for k in range(200):
        args = _args(cls, rng, zeros=(k % 25 == 0))
        ref = cls(*args).pack(mav)
        encoded = make(*args)
        assert isinstance(encoded, Encoded) and encoded.get_type() == name
        assert enc.pack(encoded) == ref
        assert encoded.pack(mav) == ref                  # what a pymavlink-packing link (GcsLink) sends


@pytest.mark.parametrize("name", SITL_LINK)
def test_light_decoder_reads_pymavlinks_values_bit_for_bit(name):
    """LightDecoder: pymavlink's field values (floats bit for bit, NaN included), ids and sequence numbers."""
    cls, rng = _cls(name), random.Random(name + "light")
    enc, light, parser = FastEncoder(1, 25), LightDecoder(), _parser()
    for k in range(200):
        args = _args(cls, rng, zeros=(k % 20 == 0))
        packet = enc.pack(cls(*args))
        (ref,) = parser.parse_buffer(bytearray(packet))
        (got,) = light.parse(packet)
        assert isinstance(got, LightMessage) and got.get_type() == name and got.get_msgId() == cls.id
        assert got.get_fieldnames() == cls.fieldnames
        assert (got.get_srcSystem(), got.get_srcComponent(), got.get_seq()) == (1, 25, k % 256)
        for field, ftype in zip(cls.fieldnames, cls.fieldtypes):
            assert _same(getattr(got, field), getattr(ref, field)), field
            if ftype == "char":
                assert getattr(got, f"_{field}_raw") == getattr(ref, f"_{field}_raw")
        assert _repacked(got) == packet                  # a light message packs back to its packet
        back = got.to_pymavlink()
        assert type(back) is cls and back.pack(mavlink.MAVLink(None, 1, 25)) == \
            FastEncoder(1, 25, advance_seq=False).pack(ref)
        if not _has_nan(ref):
            assert got.to_dict() == ref.to_dict()
    assert light.rejected == 0 and light.accepted == 200


@pytest.mark.parametrize("name", SITL_LINK)
def test_payload_link_delivers_what_the_light_decoder_parses(name):
    """PayloadLink (the offline runner's link): the messages LightDecoder parses from FastEncoder's packets of the
    same messages -- field values bit for bit (NaN, infinities, trailing zeros included), ids, sequence numbers --
    from payloads (``Encoded``), light messages and pymavlink objects alike."""
    cls, rng = _cls(name), random.Random(name + "payload")
    enc, light, link = FastEncoder(1, 25), LightDecoder(), PayloadLink(1, 25)
    encode = getattr(MESSAGES, f"{name.lower()}_encode")
    for k in range(100):
        args = _args(cls, rng, zeros=(k % 20 == 0))
        sent = [encode(*args), cls(*args), encode(*args).to_light()]
        want = light.parse(enc.pack_many(sent))
        got = link.deliver(sent)
        assert len(got) == len(want) == 3
        for a, b in zip(got, want):
            assert type(a) is type(b)
            assert (a.get_srcSystem(), a.get_srcComponent(), a.get_seq()) == (b.get_srcSystem(),
                                                                               b.get_srcComponent(), b.get_seq())
            for field, ftype in zip(cls.fieldnames, cls.fieldtypes):
                assert _same(getattr(a, field), getattr(b, field)), field
                if ftype == "char":
                    assert getattr(a, f"_{field}_raw") == getattr(b, f"_{field}_raw")
    assert link.seq == enc.seq == 300 % 256
    with pytest.raises(ValueError, match="sysid"):
        PayloadLink(256, 1)


@pytest.mark.parametrize("name", SITL_LINK)
def test_payload_link_messages_are_what_it_delivers(name):
    """``link.messages.<name>_encode(...)`` (the runner's path, no payload object): the message ``link.deliver`` of
    ``MESSAGES.<name>_encode(...)`` returns, fields bit for bit, ids and the same run of sequence numbers."""
    cls, rng = _cls(name), random.Random(name + "delivered")
    direct, via = PayloadLink(1, 25, seq=250), PayloadLink(1, 25, seq=250)
    encode = getattr(MESSAGES, f"{name.lower()}_encode")
    delivered = getattr(direct.messages, f"{name.lower()}_encode")
    for k in range(100):
        args = _args(cls, rng, zeros=(k % 20 == 0))
        a, (b,) = delivered(*args), via.deliver([encode(*args)])
        assert type(a) is type(b) and a.get_type() == name
        assert (a.get_srcSystem(), a.get_srcComponent(), a.get_seq()) == (1, 25, (250 + k) % 256) == \
            (b.get_srcSystem(), b.get_srcComponent(), b.get_seq())
        for field, ftype in zip(cls.fieldnames, cls.fieldtypes):
            assert _same(getattr(a, field), getattr(b, field)), field
            if ftype == "char":
                assert getattr(a, f"_{field}_raw") == getattr(b, f"_{field}_raw")
    assert direct.seq == via.seq == (250 + 100) % 256
    with pytest.raises(AttributeError):
        direct.messages.attitude          # only the *_encode verbs


def test_light_messages_serve_the_link():
    """What sim_link, the GPS forwarding and the processes read: attributes, get_fieldnames, to_dict, ==, str."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=25)
    raw = mav.gps_raw_int_encode(1234567, 4, -198699000, -439606000, 850123, 65535, 65535, 120, 9000, 12,
                                 850123, 500, 800, 50, 0, 0)
    packet = FastEncoder(1, 25).pack(raw)
    (ref,) = _parser().parse_buffer(bytearray(packet))
    (got,) = LightDecoder().parse(packet)
    (again,) = LightDecoder().parse(packet)
    assert {f: getattr(got, f) for f in got.get_fieldnames()} == {f: getattr(ref, f) for f in ref.get_fieldnames()}
    assert got.to_dict() == ref.to_dict() and got.lat == -198699000 and got.h_acc == 500
    assert got == again and got != LightDecoder().parse(FastEncoder(1, 26).pack(raw))[0]
    text = mav.statustext_encode(mavlink.MAV_SEVERITY_CRITICAL, b"crash: load hit the ground")
    (st,) = LightDecoder().parse(FastEncoder(1, 25).pack(text))
    assert st.text == "crash: load hit the ground" and st.severity == 2 and str(st) == str(text)
    assert MESSAGES.statustext_encode(2, b"crash").text == "crash"      # an Encoded reads as its fields


@pytest.mark.parametrize("seed", [5, 8])
def test_light_decoder_accepts_and_rejects_what_the_fast_decoder_does(seed):
    """The same framing code: bit flips and truncations drop the same packets and count the same stretches."""
    data, packets = _datagram(6, seed=seed)
    rng = random.Random(seed)
    for _ in range(400):
        flipped = bytearray(data)
        if rng.random() < 0.5:
            bit = rng.randrange(8 * len(data))
            flipped[bit // 8] ^= 1 << (bit % 8)
        else:
            del flipped[rng.randrange(len(flipped)):]
        fast, light = FastDecoder(), LightDecoder()
        want = [bytes(m.get_msgbuf()) for m in fast.parse(bytes(flipped))]
        assert [_repacked(m) for m in light.parse(bytes(flipped))] == want
        assert (light.rejected, light.accepted) == (fast.rejected, fast.accepted)
