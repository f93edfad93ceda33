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

The CRC is the function pymavlink's ``x25crc`` uses, ``fastcrc``'s ``mcrf4xx``
(pymavlink 2.4.50 requires fastcrc); without fastcrc, pymavlink's pure-Python
``x25crc`` (then the codec is 4-10x slower, about pymavlink's own speed; see
``benchmarks/bench_codec.py``).
"""

from __future__ import annotations

import inspect
import re
import struct

from pymavlink.dialects.v20 import common as mavlink

__all__ = ["FastEncoder", "FastDecoder", "crc16"]

_MAGIC_V2, _MAGIC_V1 = mavlink.PROTOCOL_MARKER_V2, mavlink.PROTOCOL_MARKER_V1
_IFLAG_SIGNED = mavlink.MAVLINK_IFLAG_SIGNED
_SIGNATURE_LEN = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN
_V2_HEAD = struct.Struct("<BBBBBBHB")      # the v2 header after the magic byte: len .. msgid (9 bytes)
_V2_UNPACK = struct.Struct("<BBBBBBBHB")   # the whole v2 header, magic first (10 bytes)
_V1_UNPACK = struct.Struct("<BBBBBB")      # the v1 header (6 bytes)
_CRC = struct.Struct("<H")
_FIND_MAGIC = re.compile(b"[\xfd\xfe]").search
_Header = mavlink.MAVLink_header

if mavlink.mcrf4xx is not None:
    _mcrf4xx = mavlink.mcrf4xx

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

    __slots__ = ("cls", "msgid", "extra", "size", "unpack", "pack_msg", "pack_args", "build")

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
                strs += f"    r_{name} = t[{p}].rstrip(b'\\x00')\n"
                items.append(f"'_{name}_raw': r_{name}, "
                             f"'{name}': r_{name}.split(b'\\x00', 1)[0].decode('ascii', errors='replace')")
            elif kind:
                items.append(f"'{name}': list(t[{p}:{p + kind}])")
            else:
                items.append(f"'{name}': t[{p}]")
        src = (f"def pack_msg(m):\n    return _pack({', '.join(a for a, _ in wire_args)})\n"
               f"def pack_args({', '.join(params)}):\n    return _pack({', '.join(b for _, b in wire_args)})\n"
               f"def build(t, hdr, msgbuf, payload, crc):\n{strs}    return {{{', '.join(items)}}}\n")
        exec(compile(src, f"<wire:{cls.msgname}>", "exec"), ns)
        self.pack_msg, self.pack_args, self.build = ns["pack_msg"], ns["pack_args"], ns["build"]


_SPECS: dict[type, _Spec] = {}


def _spec_of(cls) -> _Spec:
    spec = _SPECS.get(cls)
    if spec is None:
        spec = _SPECS[cls] = _Spec(cls)
    return spec


def _class_named(name: str, dialect=mavlink):
    """The message class of ``"ATTITUDE"``, ``"attitude"`` or ``"attitude_encode"``."""
    key = name[:-len("_encode")] if name.endswith("_encode") else name
    cls = getattr(dialect, f"MAVLink_{key.lower()}_message", None)
    if cls is None:
        raise AttributeError(f"no MAVLink message {key.upper()} in {dialect.__name__}")
    return cls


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
        return b"\xfd" + body + _CRC.pack(crc16(body, spec.extra))

    def pack(self, msg) -> bytes:
        """The packet of one pymavlink message object."""
        spec = _SPECS.get(type(msg)) or _spec_of(type(msg))
        return self._frame(spec, spec.pack_msg(msg))

    def pack_many(self, msgs) -> bytes:
        """The packets of several message objects back to back (one datagram)."""
        return b"".join([self.pack(m) for m in msgs])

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
        while i < n:
            c = data[i]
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
        size = spec.size
        if plen == size:
            payload = data[start:stop]
        elif plen < size:
            payload = data[start:stop] + bytes(size - plen)    # MAVLink 2 truncation: the zeros come back
        else:
            payload = data[start:start + size]
        msgbuf = bytearray(data[i:end])
        msg = object.__new__(spec.cls)
        hdr = _Header(msgid, incompat, compat, plen, seq, sysid, compid)
        msg.__dict__ = spec.build(spec.unpack(payload), hdr, msgbuf, msgbuf[6:stop - i], crc)   # pymavlink's _payload
        return msg, end
