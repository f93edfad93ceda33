"""A thin MAVLink 2 codec for the SITL link: pymavlink's bytes and messages at a fraction of the cost.

pymavlink's pure-Python ``msg.pack(mav)`` and ``parse_buffer`` cost tens of
microseconds per message; the offline runner passes about ten messages through
them every control period. :class:`FastEncoder` and :class:`FastDecoder` do the
same work from pymavlink's own class metadata (``id``, ``crc_extra``,
``ordered_fieldnames``, ``fieldtypes``, ``array_lengths`` and the wire-order
``unpacker`` struct), compiled once per message class into one struct call plus
one CRC call:

- the bytes are identical to pymavlink's (MAVLink 2, unsigned, trailing zeros
  of the payload truncated, CRC-16/MCRF4XX with ``crc_extra``), so every
  MAVLink tool parses them;
- the decoded objects are real pymavlink message instances with the same
  ``__dict__`` as pymavlink's decode of the same bytes (fields, ``_X_raw``
  strings, header, ``_msgbuf``, ``_crc``), so ``get_type()``,
  ``get_fieldnames()``, ``get_srcSystem()``, ``to_dict()`` and ``==`` work.

The SITL link itself goes thinner still, both ways on the same bytes:

- :data:`MESSAGES` stands in for a ``mavlink.MAVLink`` as the ``mav`` of
  ``*_encode(...)`` calls and returns :class:`Encoded` payloads (one struct call,
  no message object); :class:`FastEncoder` frames them with its ids, sequence
  number and CRC, so the packets are the ones pymavlink packs from the same values;
- :class:`LightDecoder` parses into :class:`LightMessage` s: the fields (the
  values pymavlink decodes, bit for bit) and the header, ``get_type()``,
  ``get_fieldnames()``, ``get_srcSystem()``, ``to_dict()``, and
  ``to_pymavlink()`` for anything that needs the real object.

The CRC is the function pymavlink's ``x25crc`` uses, ``fastcrc``'s ``mcrf4xx``
(pymavlink 2.4.50 requires fastcrc); without fastcrc, pymavlink's pure-Python
``x25crc`` (then the codec is 4-10x slower, about pymavlink's own speed; see
``benchmarks/bench_codec.py``).
"""

from __future__ import annotations

import functools
import inspect
import re
import struct
import sys
import textwrap

from pymavlink.dialects.v20 import common as mavlink

__all__ = ["FastEncoder", "FastDecoder", "LightDecoder", "LightMessage", "Encoded", "MESSAGES", "PayloadLink",
           "crc16"]

_MAGIC_V2, _MAGIC_V1 = mavlink.PROTOCOL_MARKER_V2, mavlink.PROTOCOL_MARKER_V1
_IFLAG_SIGNED = mavlink.MAVLINK_IFLAG_SIGNED
_SIGNATURE_LEN = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN
_V2_HEAD = struct.Struct("<BBBBBBHB")      # the v2 header after the magic byte: len .. msgid (9 bytes)
_V2_UNPACK = struct.Struct("<BBBBBBBHB")   # the whole v2 header, magic first (10 bytes)
_V1_UNPACK = struct.Struct("<BBBBBB")      # the v1 header (6 bytes)
_CRC = struct.Struct("<H")
_FIND_MAGIC = re.compile(b"[\xfd\xfe]").search
_Header = mavlink.MAVLink_header

_mcrf4xx = mavlink.mcrf4xx      # fastcrc's (None without it: then the light decoder's inline path is off too)
if _mcrf4xx is not None:
    def crc16(data, extra: bytes) -> int:
        """CRC-16/MCRF4XX of ``data`` then ``extra`` (the MAVLink checksum, crc_extra appended)."""
        return _mcrf4xx(extra, _mcrf4xx(data, 0xFFFF))
else:   # pymavlink's pure-Python fallback
    def crc16(data, extra: bytes) -> int:
        """CRC-16/MCRF4XX of ``data`` then ``extra`` (the MAVLink checksum, crc_extra appended)."""
        crc = mavlink.x25crc(bytes(data))
        crc.accumulate(extra)
        return crc.crc


# ---------------------------------------------------------------------------- per-class metadata

class _Spec:
    """One message class compiled: its payload packers, its field builder and its framing constants."""

    __slots__ = ("cls", "msgid", "extra", "size", "unpack", "pack_msg", "pack_args", "build", "light",
                 "build_light", "encoded", "delivered", "float_tail", "light_of")

    def __init__(self, cls):
        for name in cls.fieldnames:
            if not name.isidentifier():
                raise ValueError(f"{cls.__name__}: field name {name!r} is not an identifier")
        self.cls = cls
        self.msgid = int(cls.id)
        self.extra = bytes([cls.crc_extra])
        unpacker = struct.Struct(cls.unpacker.format)   # the wire-order format, as pymavlink packs it
        self.size = unpacker.size
        self.unpack = unpacker.unpack
        ftype = dict(zip(cls.fieldnames, cls.fieldtypes))
        wire_args, tuple_pos, pos = [], {}, 0          # tuple_pos: field -> (index in the unpacked tuple, kind)
        for name, alen in zip(cls.ordered_fieldnames, cls.array_lengths):
            if ftype[name] == "char":                  # one "Ns" (or "c") item, packed from the raw bytes
                wire_args.append((f"m._{name}_raw", name))
                tuple_pos[name] = (pos, "str")
                pos += 1
            elif alen:
                wire_args.append((f"*m.{name}[:{alen}]", f"*{name}[:{alen}]"))
                tuple_pos[name] = (pos, alen)
                pos += alen
            else:
                wire_args.append((f"m.{name}", name))
                tuple_pos[name] = (pos, 0)
                pos += 1
        ns = {"_pack": unpacker.pack, "_FN": cls.fieldnames, "_TYPE": cls.msgname,
              "_IFIELD": cls.instance_field, "_IOFF": cls.instance_offset}
        params, signature = [], inspect.signature(cls.__init__).parameters
        for name in cls.fieldnames:
            default = signature[name].default
            if default is inspect.Parameter.empty:
                params.append(name)
            else:
                ns[f"_d_{name}"] = default
                params.append(f"{name}=_d_{name}")
        # the __dict__ of pymavlink's decode: MAVLink_message.__init__'s slots, the class's, the fields
        items = ["'_header': hdr", "'_payload': payload", "'_msgbuf': msgbuf", "'_crc': crc", "'_fieldnames': _FN",
                 "'_type': _TYPE", "'_signed': False", "'_link_id': None", "'_instances': None",
                 "'_instance_field': _IFIELD", "'_instance_offset': _IOFF"]
        strs = ""
        for name in cls.fieldnames:
            p, kind = tuple_pos[name]
            if kind == "str":      # decode rstrips NULs, then __init__ keeps the raw bytes and the text up to a NUL
                strs += f"    r_{name}, s_{name} = _TEXTS.get(t[{p}]) or _text(t[{p}])\n"
                items.append(f"'_{name}_raw': r_{name}, '{name}': s_{name}")
            elif kind:
                items.append(f"'{name}': list(t[{p}:{p + kind}])")
            else:
                items.append(f"'{name}': t[{p}]")
        # the light message: slots for the fields (and the raw bytes of strings), the same values
        slots, sets = [], ""
        for name in cls.fieldnames:
            p, kind = tuple_pos[name]
            if kind == "str":
                slots += [name, f"_{name}_raw"]
                sets += f"    m._{name}_raw, m.{name} = _TEXTS.get(t[{p}]) or _text(t[{p}])\n"
            elif kind:
                slots.append(name)
                sets += f"    m.{name} = list(t[{p}:{p + kind}])\n"
            else:
                slots.append(name)
                sets += f"    m.{name} = t[{p}]\n"
        self.light = ns["_L"] = type(f"Light_{cls.msgname}", (LightMessage,),
                                     {"__slots__": tuple(slots), "_type": cls.msgname, "_msgid": self.msgid,
                                      "_fieldnames": tuple(cls.fieldnames), "_cls": cls, "__module__": __name__})
        # a float array last on the wire (DEBUG_FLOAT_ARRAY's data): the light message reads it from the bytes
        # that came, as a memoryview of floats (the values of struct's "<f"), the truncated ones 0.0
        last, last_len = cls.ordered_fieldnames[-1], cls.array_lengths[-1]
        head_format = unpacker.format[:-len(f"{last_len}f")]
        tail_sets = sets.replace(f"    m.{last} = list(t[{tuple_pos[last][0]}:{tuple_pos[last][0] + last_len}])\n",
                                 f"    m.{last} = tail\n")
        self.float_tail = (_FLOATS_LITTLE_ENDIAN and last_len > 0 and ftype[last] == "float" and tail_sets != sets
                           and unpacker.format.endswith(f"{last_len}f")
                           and struct.calcsize(head_format) + 4 * last_len == unpacker.size)
        # light_of(data, start, stop, sysid, compid, seq): the light message of the payload data[start:stop], its
        # truncated zeros back (as payload_of); with a float tail whose head came whole, the first branch reads it
        head = ""
        if self.float_tail:
            ns["_unpack_head"] = struct.Struct(head_format).unpack_from
            size, head_size = unpacker.size, struct.calcsize(head_format)
            head = (f"    if {head_size} <= plen <= {size}:\n"
                    f"        body = data[start + {head_size}:stop]\n"
                    f"        cut = (plen - {head_size}) & 3\n"
                    f"        if cut:\n"
                    f"            body += _ZEROS[:4 - cut]\n"
                    f"        tail = memoryview(body).cast('f').tolist()\n"
                    f"        tail += _ZERO_FLOATS[len(tail):{last_len}]\n"
                    f"        t = _unpack_head(data, start)\n"
                    f"        m = _new(_L)\n"
                    f"        m._srcSystem = sysid\n        m._srcComponent = compid\n        m._seq = seq\n"
                    f"{textwrap.indent(tail_sets, '    ')}        return m\n")
        ns["_ZEROS"], ns["_ZERO_FLOATS"], ns["_unpack_from"] = _ZEROS, _ZERO_FLOATS, unpacker.unpack_from
        ns["_new"], ns["_Encoded"], ns["_spec"], ns["_unpack"] = object.__new__, Encoded, self, unpacker.unpack
        ns["_TEXTS"], ns["_text"] = _TEXTS, _text
        src = (f"def pack_msg(m):\n    return _pack({', '.join(a for a, _ in wire_args)})\n"
               f"def pack_args({', '.join(params)}):\n    return _pack({', '.join(b for _, b in wire_args)})\n"
               f"def encoded({', '.join(params)}):\n"
               f"    return _Encoded(_spec, _pack({', '.join(b for _, b in wire_args)}))\n"
               f"def build(t, hdr, msgbuf, payload, crc):\n{strs}    return {{{', '.join(items)}}}\n"
               f"def build_light(t, sysid, compid, seq):\n    m = _new(_L)\n"
               f"    m._srcSystem = sysid\n    m._srcComponent = compid\n    m._seq = seq\n{sets}    return m\n"
               f"def delivered(_link, {', '.join(params)}):\n"
               f"    t = _unpack(_pack({', '.join(b for _, b in wire_args)}))\n"
               f"    m = _new(_L)\n    seq = _link.seq\n    _link.seq = (seq + 1) & 0xFF\n"
               f"    m._srcSystem = _link.sysid\n    m._srcComponent = _link.compid\n    m._seq = seq\n"
               f"{sets}    return m\n"
               f"def light_of(data, start, stop, sysid, compid, seq):\n    plen = stop - start\n{head}"
               f"    t = _unpack(data[start:stop] + _ZEROS[:{self.size} - plen]) if plen < {self.size} "
               f"else _unpack_from(data, start)\n    m = _new(_L)\n"
               f"    m._srcSystem = sysid\n    m._srcComponent = compid\n    m._seq = seq\n{sets}    return m\n")
        exec(compile(src, f"<wire:{cls.msgname}>", "exec"), ns)
        self.pack_msg, self.pack_args, self.build = ns["pack_msg"], ns["pack_args"], ns["build"]
        self.build_light, self.encoded, self.delivered = ns["build_light"], ns["encoded"], ns["delivered"]
        self.light_of = ns["light_of"]

    def payload_of(self, data: bytes, start: int, stop: int) -> bytes:
        """The payload of ``size`` bytes that ``data[start:stop]`` carries: its truncated zeros back (MAVLink 2),
        or cut to the fields this dialect knows."""
        size = self.size
        if stop - start < size:
            return data[start:stop] + _ZEROS[:size - (stop - start)]
        return data[start:start + size]


_FLOATS_LITTLE_ENDIAN = sys.byteorder == "little" and struct.calcsize("f") == 4     # memoryview's "f": "<f"
_ZEROS = bytes(256)                         # a payload's truncated zeros (a payload has at most 255 bytes)
_ZERO_FLOATS = [0.0] * 64                   # a float array's truncated zeros (the longest in common: 58)

_SPECS: dict[type, _Spec] = {}
_TEXTS: dict[bytes, tuple[bytes, str]] = {}       # a char field's wire bytes -> (raw, text), the names that repeat


def _text(wire: bytes) -> tuple[bytes, str]:
    """A char field as pymavlink decodes it: the bytes without trailing NULs, the text up to the first NUL
    (remembered for the first 256 distinct values: a link's names, ``servo_load`` and ``truth``, repeat)."""
    raw = wire.rstrip(b"\x00")
    out = raw, raw.split(b"\x00", 1)[0].decode("ascii", errors="replace")
    if len(_TEXTS) < 256:
        _TEXTS[wire] = out
    return out


def _spec_of(cls) -> _Spec:
    """The compiled spec of a pymavlink message class (or of its light class)."""
    spec = _SPECS.get(cls)
    if spec is None:
        spec = _SPECS[cls] = _Spec(cls)
        _SPECS[spec.light] = spec
    return spec


# ---------------------------------------------------------------------------- light messages

class LightMessage:
    """A decoded message without pymavlink's bookkeeping: the fields as attributes, the header's ids.

    One subclass per message type (``Light_ATTITUDE`` ...), made from pymavlink's
    class metadata; field values are the ones pymavlink's decode gives, bit for
    bit (strings: the text up to the first NUL, the bytes in ``_<name>_raw``).
    """

    __slots__ = ("_srcSystem", "_srcComponent", "_seq")
    _type = "UNKNOWN"
    _msgid = -1
    _fieldnames: tuple = ()
    _cls = None

    def get_type(self) -> str:
        return self._type

    def get_msgId(self) -> int:
        return self._msgid

    def get_fieldnames(self) -> list:
        return list(self._fieldnames)

    def get_srcSystem(self) -> int:
        return self._srcSystem

    def get_srcComponent(self) -> int:
        return self._srcComponent

    def get_seq(self) -> int:
        return self._seq

    def to_dict(self) -> dict:
        """``{"mavpackettype": type, field: value, ...}``, as pymavlink's ``to_dict``."""
        d = {"mavpackettype": self._type}
        for name in self._fieldnames:
            d[name] = getattr(self, name)
        return d

    def to_pymavlink(self):
        """The pymavlink message object of the same fields and ids (header fields, not ``_msgbuf``)."""
        spec = _SPECS[type(self)]
        args = {name: getattr(self, f"_{name}_raw") if t == "char" else getattr(self, name)
                for name, t in zip(spec.cls.fieldnames, spec.cls.fieldtypes)}
        msg = spec.cls(**args)
        msg._header = _Header(self._msgid, 0, 0, 0, self._seq, self._srcSystem, self._srcComponent)
        return msg

    def __eq__(self, other) -> bool:
        return (type(other) is type(self) and self._srcSystem == other._srcSystem
                and self._srcComponent == other._srcComponent and self._seq == other._seq
                and all(getattr(self, f) == getattr(other, f) for f in self._fieldnames))

    __hash__ = None

    def __repr__(self) -> str:
        return f"{self._type} {{" + ", ".join(f"{f} : {getattr(self, f)}" for f in self._fieldnames) + "}"


class Encoded:
    """One message's payload packed in wire order (not yet truncated), waiting for its header and CRC.

    :data:`MESSAGES` ``.<name>_encode(...)`` makes it; :class:`FastEncoder` frames
    it with its ids and sequence number: the packet pymavlink packs from the
    same constructor arguments.
    """

    __slots__ = ("spec", "payload")

    def __init__(self, spec: "_Spec", payload: bytes):
        self.spec, self.payload = spec, payload

    def get_type(self) -> str:
        return self.spec.cls.msgname

    def to_light(self, sysid: int = 0, compid: int = 0, seq: int = 0) -> LightMessage:
        """The fields this payload decodes to, as a :class:`LightMessage`."""
        return self.spec.build_light(self.spec.unpack(self.payload), sysid, compid, seq)

    def to_pymavlink(self):
        """The pymavlink message object of these fields (for a link that packs and signs with pymavlink)."""
        return self.to_light().to_pymavlink()

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        """pymavlink's ``msg.pack(mav)`` of these fields (ids, sequence number and signing from ``mav``)."""
        return self.to_pymavlink().pack(mav, force_mavlink1=force_mavlink1)

    def __getattr__(self, name: str):
        if name.startswith("__"):
            raise AttributeError(name)
        return getattr(self.to_light(), name)


class _EncodedMessages:
    """A stand-in for a ``mavlink.MAVLink`` as the ``mav`` of ``*_encode`` calls: each returns an :class:`Encoded`.

    The arguments are the message class's constructor's (same order, same
    defaults); string fields take bytes, as pymavlink's do.
    """

    def __getattr__(self, name: str):
        if not name.endswith("_encode"):
            raise AttributeError(name)
        fn = _spec_of(_class_named(name)).encoded
        setattr(self, name, fn)     # later look-ups skip __getattr__
        return fn


#: ``MESSAGES.attitude_encode(...)`` etc.: payloads for :class:`FastEncoder`, no message objects.
MESSAGES = _EncodedMessages()


def _class_named(name: str, dialect=mavlink):
    """The message class of ``"ATTITUDE"``, ``"attitude"`` or ``"attitude_encode"``."""
    key = name[:-len("_encode")] if name.endswith("_encode") else name
    cls = getattr(dialect, f"MAVLink_{key.lower()}_message", None)
    if cls is None:
        raise AttributeError(f"no MAVLink message {key.upper()} in {dialect.__name__}")
    return cls


def _spec_and_payload(msg) -> tuple[_Spec, bytes]:
    """(spec, payload in wire order) of an :class:`Encoded`, a :class:`LightMessage` or a pymavlink message."""
    if type(msg) is Encoded:
        return msg.spec, msg.payload
    spec = _SPECS.get(type(msg)) or _spec_of(type(msg))
    return spec, spec.pack_msg(msg)


# ---------------------------------------------------------------------------- encoder

class FastEncoder:
    """MAVLink 2 packets of one sender (``sysid``, ``compid``), byte-identical to pymavlink's.

    Parameters
    ----------
    sysid, compid : int
        Source system and component of every packet.
    advance_seq : bool
        True (default): every packet takes ``seq`` and increments it modulo 256,
        the bytes ``mav.send(msg)`` writes. False: ``seq`` stays put, the bytes of
        ``msg.pack(mav)`` without ``send`` (what ``WireCodec`` and ``MavUdp`` send today).
    seq : int
        The first packet's sequence number.

    Notes
    -----
    ``pack(msg)`` packs a pymavlink message object (from ``mav.attitude_encode(...)``
    etc.); ``packer(cls)`` and ``packets.<name>_encode(...)`` skip the object and
    pack the constructor's arguments directly (same signature, same defaults).
    Unlike pymavlink's ``pack`` it does not store ``_msgbuf``/``_header`` on the
    message object, and it never signs.
    """

    def __init__(self, sysid: int, compid: int, *, advance_seq: bool = True, seq: int = 0):
        if not (0 <= sysid <= 255 and 0 <= compid <= 255 and 0 <= seq <= 255):
            raise ValueError(f"FastEncoder: sysid {sysid}, compid {compid}, seq {seq} must be 0..255")
        self.sysid, self.compid = int(sysid), int(compid)
        self.advance_seq = bool(advance_seq)
        self.seq = int(seq)
        self._packers: dict[type, object] = {}
        self.packets = _Packets(self)

    def _frame(self, spec: _Spec, payload: bytes) -> bytes:
        """Header + payload (trailing zeros stripped, at least one byte kept) + CRC."""
        body = payload.rstrip(b"\x00") or payload[:1]
        seq = self.seq
        if self.advance_seq:
            self.seq = (seq + 1) & 0xFF
        msgid = spec.msgid
        body = _V2_HEAD.pack(len(body), 0, 0, seq, self.sysid, self.compid, msgid & 0xFFFF, msgid >> 16) + body
        crc = crc16(body, spec.extra) if _mcrf4xx is None else _mcrf4xx(spec.extra, _mcrf4xx(body, 0xFFFF))
        return b"".join((b"\xfd", body, _CRC.pack(crc)))

    def pack(self, msg) -> bytes:
        """The packet of one message: an :class:`Encoded`, a :class:`LightMessage` or a pymavlink object."""
        if type(msg) is Encoded:
            return self._frame(msg.spec, msg.payload)
        return self._frame(*_spec_and_payload(msg))

    def pack_many(self, msgs) -> bytes:
        """The packets of several message objects back to back (one datagram)."""
        frame, encoded = self._frame, Encoded
        return b"".join([frame(m.spec, m.payload) if type(m) is encoded else frame(*_spec_and_payload(m))
                         for m in msgs])

    def packer(self, cls):
        """A function of the message's fields (the signature of ``cls(...)``) returning its packet.

        ``cls`` is a message class (``mavlink.MAVLink_attitude_message``) or its
        name (``"ATTITUDE"``). String fields take bytes, as pymavlink's do.
        """
        if isinstance(cls, str):
            cls = _class_named(cls)
        fn = self._packers.get(cls)
        if fn is None:
            spec = _spec_of(cls)
            frame, pack_args = self._frame, spec.pack_args

            def fn(*args, **kwargs):
                return frame(spec, pack_args(*args, **kwargs))

            fn.__name__ = f"{cls.msgname.lower()}_packet"
            fn.__doc__ = f"MAVLink 2 packet of {cls.msgname}: arguments as ``{cls.__name__}``."
            self._packers[cls] = fn
        return fn


class _Packets:
    """A stand-in for a ``mavlink.MAVLink`` as the ``mav`` of ``*_encode`` calls: each returns packet bytes.

    ``encode_sensor_frame(enc.packets, frame)`` returns the frame's packets
    (a list of bytes) instead of message objects; ``b"".join`` is the datagram.
    """

    def __init__(self, enc: FastEncoder):
        self._enc = enc

    def __getattr__(self, name: str):
        if not name.endswith("_encode"):
            raise AttributeError(name)
        fn = self._enc.packer(_class_named(name))
        setattr(self, name, fn)     # later look-ups skip __getattr__
        return fn


# ---------------------------------------------------------------------------- decoder

class FastDecoder:
    """Whole MAVLink packets of one datagram parsed into pymavlink message objects.

    Parameters
    ----------
    dialect : module
        pymavlink dialect whose ``mavlink_map`` names the known messages
        (default: common).

    Attributes
    ----------
    rejected : int
        Bad stretches dropped: each packet that fails its CRC, has unknown
        incompatibility flags, an unknown message id or is cut short, and each
        run of bytes outside any packet. A failed packet's bytes are searched
        again for a start byte, so a corrupted length byte cannot swallow the good
        packets behind it (candidates inside it are not counted again).
    accepted : int
        Packets decoded.

    Notes
    -----
    v1 packets are decoded too. Signed packets are accepted without checking the
    signature, as pymavlink's parser does when it has no secret key.
    """

    _light = False

    def __init__(self, dialect=mavlink):
        self._map = dialect.mavlink_map
        self._specs: dict[int, _Spec | None] = {}
        self.rejected = 0
        self.accepted = 0

    def _spec(self, msgid: int) -> _Spec | None:
        try:
            return self._specs[msgid]
        except KeyError:
            cls = self._map.get(msgid)
            spec = self._specs[msgid] = _spec_of(cls) if cls is not None else None
            return spec

    def parse(self, data) -> list:
        """The messages of ``data`` (bytes-like) in order; anything else is dropped and counted, never raised."""
        if type(data) is not bytes:
            data = bytes(data)
        n = len(data)
        out = []
        i = 0
        counted_to = 0      # bytes before this index belong to a stretch already counted in ``rejected``
        light, specs = self._light, self._specs
        while i < n:
            c = data[i]
            if light and c == _MAGIC_V2 and n - i >= 12:     # a whole unsigned v2 packet of a known id, inline
                _, plen, incompat, _, seq, sysid, compid, lo, hi = _V2_UNPACK.unpack_from(data, i)
                stop = i + 10 + plen
                spec = specs.get(lo | (hi << 16))
                if (not incompat and stop + 2 <= n and spec is not None and _mcrf4xx is not None     # crc16 inlined
                        and _mcrf4xx(spec.extra, _mcrf4xx(data[i + 1:stop], 0xFFFF))
                        == data[stop] | (data[stop + 1] << 8)):
                    try:
                        out.append(spec.light_of(data, i + 10, stop, sysid, compid, seq))
                        i = stop + 2
                        continue
                    except Exception:   # a field the struct or the builder refuses: as _packet counts it
                        pass
            if c != _MAGIC_V2 and c != _MAGIC_V1:
                m = _FIND_MAGIC(data, i)
                j = m.start() if m is not None else n
                if i >= counted_to:
                    self.rejected += 1
                counted_to = max(counted_to, j)
                i = j
                continue
            try:
                msg, end = self._packet(data, i, n, c)
            except Exception:   # a field the struct or the builder refuses
                msg, end = None, i + 1
            if msg is not None:
                out.append(msg)
                i = end
                continue
            if i >= counted_to:
                self.rejected += 1
            counted_to = max(counted_to, min(end, n))
            i += 1
        self.accepted += len(out)
        return out

    def _packet(self, data: bytes, i: int, n: int, magic: int):
        """(message, end) of the packet starting at ``i``, or (None, the end it claims)."""
        if magic == _MAGIC_V2:
            if n - i < 12:
                return None, n
            _, plen, incompat, compat, seq, sysid, compid, lo, hi = _V2_UNPACK.unpack_from(data, i)
            start = i + 10
            end = start + plen + 2
            if incompat:
                if incompat & ~_IFLAG_SIGNED:
                    return None, end
                end += _SIGNATURE_LEN
            if end > n:
                return None, end
            msgid = lo | (hi << 16)
        else:
            if n - i < 8:
                return None, n
            _, plen, seq, sysid, compid, msgid = _V1_UNPACK.unpack_from(data, i)
            incompat = compat = 0
            start = i + 6
            end = start + plen + 2
            if end > n:
                return None, end
        spec = self._specs.get(msgid) or self._spec(msgid)
        if spec is None:
            return None, end
        stop = start + plen
        crc = data[stop] | (data[stop + 1] << 8)
        if crc16(data[i + 1:stop], spec.extra) != crc:
            return None, end
        if self._light:
            return spec.light_of(data, start, stop, sysid, compid, seq), end
        payload = spec.payload_of(data, start, stop)
        msgbuf = bytearray(data[i:end])
        msg = object.__new__(spec.cls)
        hdr = _Header(msgid, incompat, compat, plen, seq, sysid, compid)
        msg.__dict__ = spec.build(spec.unpack(payload), hdr, msgbuf, msgbuf[6:stop - i], crc)   # pymavlink's _payload
        return msg, end


class LightDecoder(FastDecoder):
    """:class:`FastDecoder` whose messages are :class:`LightMessage` s: the same packets accepted and
    rejected, the same field values, a fraction of the cost (what the SITL link uses)."""

    _light = True


# ---------------------------------------------------------------------------- in process

class PayloadLink:
    """One sender's messages as its receiver decodes them, without the packet around each payload.

    ``deliver(msgs)`` packs each message's payload in wire order (:class:`Encoded`, a light or a
    pymavlink message) and unpacks it into a :class:`LightMessage` with this sender's ids and
    sequence number: the messages :class:`LightDecoder` parses from :class:`FastEncoder`'s packets of
    the same messages, field for field and bit for bit. The header, the zero truncation and the
    CRC are lossless framing that only a byte stream needs; the offline runner skips them.
    """

    def __init__(self, sysid: int, compid: int, *, seq: int = 0):
        if not (0 <= sysid <= 255 and 0 <= compid <= 255 and 0 <= seq <= 255):
            raise ValueError(f"PayloadLink: sysid {sysid}, compid {compid}, seq {seq} must be 0..255")
        self.sysid, self.compid, self.seq = int(sysid), int(compid), int(seq)
        #: ``messages.<name>_encode(...)``: the light message the receiver decodes, as ``deliver`` of that
        #: payload (this sender's ids, the next sequence number), without the payload object in between.
        self.messages = _DeliveredMessages(self)

    def deliver(self, msgs) -> list:
        """The light messages a receiver decodes from ``msgs`` (what :meth:`FastEncoder.pack_many` sends)."""
        out = []
        sysid, compid, seq = self.sysid, self.compid, self.seq
        for m in msgs:
            spec, payload = _spec_and_payload(m)
            out.append(spec.build_light(spec.unpack(payload), sysid, compid, seq))
            seq = (seq + 1) & 0xFF
        self.seq = seq
        return out


class _DeliveredMessages:
    """A stand-in for a ``mavlink.MAVLink`` as the ``mav`` of ``*_encode`` calls: each returns the
    :class:`LightMessage` its :class:`PayloadLink` delivers (what ``link.deliver([MESSAGES.<name>_encode(...)])``
    returns, field for field, the link's sequence number advanced)."""

    def __init__(self, link: PayloadLink):
        self._link = link

    def __getattr__(self, name: str):
        if not name.endswith("_encode"):
            raise AttributeError(name)
        fn = functools.partial(_spec_of(_class_named(name)).delivered, self._link)
        setattr(self, name, fn)     # later look-ups skip __getattr__
        return fn
