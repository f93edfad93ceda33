"""Non-blocking MAVLink 2 UDP link to one or more ground stations.

Endpoints are strings as in ``mavutil``:

* ``udpout:HOST:PORT``: send to that address from an ephemeral local port and
  receive the replies on the same socket (the address is always a peer);
* ``udpin:HOST:PORT``: bind that address and answer whichever address talks to
  it (peers are learned from the first valid MAVLink message they send and
  forgotten after ``peer_timeout_s`` of silence).

Every outgoing message is packed once (one sequence number) and sent to every
peer of every endpoint, so each peer sees a gap-free sequence. Each remote
address has its own pymavlink parser in robust mode, so garbage, truncated
frames, CRC errors and unknown message ids are counted in :class:`LinkStats`
and dropped; nothing received raises.

PROTOCOL_VERSION (id 300) is not part of pymavlink 2.4.50's dialects: this
module defines :class:`MAVLink_protocol_version_message` and registers it in
the dialect's ``mavlink_map`` (only if the id is absent) so that both this
link and pymavlink ground stations decode it.
"""

from __future__ import annotations

import errno
import socket
import struct
import time
from dataclasses import dataclass, field
from typing import Iterable, Sequence

from pymavlink.dialects.v20 import all as mavlink

from mavlink_contract.modes import DEFAULT_COMPID, DEFAULT_GCS_ENDPOINT, DEFAULT_SYSID

MAVLINK_MSG_ID_PROTOCOL_VERSION = 300


class MAVLink_protocol_version_message(mavlink.MAVLink_message):
    """PROTOCOL_VERSION (300): MAVLink version handshake (common.xml)."""

    id = MAVLINK_MSG_ID_PROTOCOL_VERSION
    msgname = "PROTOCOL_VERSION"
    fieldnames = ["version", "min_version", "max_version", "spec_version_hash",
                  "library_version_hash"]
    ordered_fieldnames = list(fieldnames)
    fieldtypes = ["uint16_t", "uint16_t", "uint16_t", "uint8_t", "uint8_t"]
    fielddisplays_by_name: dict = {}
    fieldenums_by_name: dict = {}
    fieldunits_by_name: dict = {}
    native_format = bytearray(b"<HHHBB")
    orders = [0, 1, 2, 3, 4]
    lengths = [1, 1, 1, 8, 8]
    array_lengths = [0, 0, 0, 8, 8]
    crc_extra = 217
    unpacker = struct.Struct("<HHH8B8B")
    instance_field = None
    instance_offset = -1

    def __init__(self, version: int, min_version: int, max_version: int,
                 spec_version_hash: Sequence[int], library_version_hash: Sequence[int]):
        mavlink.MAVLink_message.__init__(self, self.id, self.msgname)
        self._fieldnames = self.fieldnames
        self._instance_field = self.instance_field
        self._instance_offset = self.instance_offset
        self.version = version
        self.min_version = min_version
        self.max_version = max_version
        self.spec_version_hash = list(spec_version_hash)
        self.library_version_hash = list(library_version_hash)

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        return self._pack(mav, self.crc_extra, self.unpacker.pack(
            self.version, self.min_version, self.max_version,
            *self.spec_version_hash[:8], *self.library_version_hash[:8]),
            force_mavlink1=force_mavlink1)


if MAVLINK_MSG_ID_PROTOCOL_VERSION not in mavlink.mavlink_map:
    mavlink.mavlink_map[MAVLINK_MSG_ID_PROTOCOL_VERSION] = MAVLink_protocol_version_message


def make_encoder(sysid: int = DEFAULT_SYSID, compid: int = DEFAULT_COMPID) -> "mavlink.MAVLink":
    """A pymavlink ``MAVLink`` object used only to build and pack messages."""
    return mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)


@dataclass
class LinkStats:
    """Counters of a :class:`GcsLink` (all monotonic)."""

    rx_datagrams: int = 0
    rx_bytes: int = 0
    rx_messages: int = 0
    rx_errors: int = 0         # bad prefix, truncated, CRC, bad length, bad signature
    rx_unknown: int = 0        # well-framed messages with an id the dialect does not know
    rx_mavlink1: int = 0       # MAVLink 1 frames (parsed and delivered)
    rx_os_errors: int = 0
    tx_messages: int = 0
    tx_datagrams: int = 0
    tx_errors: int = 0
    peers_dropped: int = 0


@dataclass
class _Peer:
    addr: tuple
    parser: "mavlink.MAVLink"
    last_heard: float
    fixed: bool = False      # udpout target: never forgotten
    valid: bool = False      # has sent at least one good message (or is fixed)


@dataclass
class _Endpoint:
    spec: str
    kind: str                # "udpin" or "udpout"
    sock: socket.socket
    target: tuple | None
    peers: dict = field(default_factory=dict)


def parse_endpoint(spec: str) -> tuple[str, str, int]:
    """Split ``'udpin:HOST:PORT'`` / ``'udpout:HOST:PORT'`` into ``(kind, host, port)``.

    Raises
    ------
    ValueError
        On any other form or a port outside 0..65535.
    """
    parts = spec.split(":")
    if len(parts) != 3 or parts[0] not in ("udpin", "udpout"):
        raise ValueError(f"endpoint {spec!r}: expected udpin:HOST:PORT or udpout:HOST:PORT")
    kind, host, port_s = parts
    try:
        port = int(port_s)
    except ValueError:
        raise ValueError(f"endpoint {spec!r}: port {port_s!r} is not an integer") from None
    if not 0 <= port <= 65535 or (kind == "udpout" and port == 0):
        raise ValueError(f"endpoint {spec!r}: port {port} out of range")
    return kind, host or "0.0.0.0", port


def _reset_parser(parser) -> None:
    """Empty a pymavlink parser's input buffer (between datagrams)."""
    parser.buf = bytearray()
    parser.buf_index = 0
    parser.expected_length = mavlink.HEADER_LEN_V1 + 2
    parser.have_prefix_error = False


class GcsLink:
    """MAVLink 2 over UDP to several ground stations, never blocking.

    Parameters
    ----------
    endpoints : iterable of str, optional
        ``udpout:HOST:PORT`` and/or ``udpin:HOST:PORT`` strings; default
        ``udpout:127.0.0.1:14550``.
    sysid, compid : int
        Source system and component of every message sent.
    signing_key : bytes, optional
        32-byte MAVLink 2 signing key. If given, outgoing messages are signed
        and unsigned or badly signed incoming messages are dropped (counted as
        errors). Default: no signing.
    link_id : int
        Signing link id.
    peer_timeout_s : float
        Learned (udpin) peers silent this long are forgotten.
    max_peers : int
        Per endpoint bound on tracked remote addresses (the least recently
        heard is dropped first).
    max_datagrams_per_poll : int
        Per endpoint bound on the datagrams read by one :meth:`poll`, so a
        flood cannot stall the caller's loop.
    rcvbuf_bytes : int
        Requested socket receive buffer (the kernel may cap it).
    clock : callable
        Monotonic time source for peer bookkeeping.
    """

    def __init__(self, endpoints: Iterable[str] | None = None, sysid: int = DEFAULT_SYSID,
                 compid: int = DEFAULT_COMPID, signing_key: bytes | None = None,
                 link_id: int = 0, peer_timeout_s: float = 30.0, max_peers: int = 16,
                 max_datagrams_per_poll: int = 500, rcvbuf_bytes: int = 1 << 20,
                 clock=time.monotonic):
        self.sysid = int(sysid)
        self.compid = int(compid)
        self.stats = LinkStats()
        self._signing_key = bytes(signing_key) if signing_key is not None else None
        self._link_id = int(link_id)
        self._peer_timeout = float(peer_timeout_s)
        self._max_peers = int(max_peers)
        self._max_dgrams = int(max_datagrams_per_poll)
        self._clock = clock
        self._rcvbuf = int(rcvbuf_bytes)
        self._enc = make_encoder(self.sysid, self.compid)
        if self._signing_key is not None:
            self._setup_signing(self._enc)
            self._enc.signing.sign_outgoing = True
        self._endpoints: list[_Endpoint] = []
        try:
            for spec in (list(endpoints) if endpoints is not None else [DEFAULT_GCS_ENDPOINT]):
                self._endpoints.append(self._open(spec))
        except Exception:
            self.close()
            raise

    # --- setup -------------------------------------------------------------------

    def _setup_signing(self, mav) -> None:
        mav.signing.secret_key = self._signing_key
        mav.signing.link_id = self._link_id
        # Signing timestamp: 10 us units since 2015-01-01 00:00:00 UTC.
        mav.signing.timestamp = max(mav.signing.timestamp,
                                    int((time.time() - 1420070400) * 1e5))

    def _open(self, spec: str) -> _Endpoint:
        kind, host, port = parse_endpoint(spec)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.setblocking(False)
            try:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, self._rcvbuf)
            except OSError:
                pass
            if kind == "udpin":
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                sock.bind((host, port))
                ep = _Endpoint(spec, kind, sock, None)
            else:
                target = (socket.gethostbyname(host), port)
                sock.bind(("", 0))
                ep = _Endpoint(spec, kind, sock, target)
                ep.peers[target] = _Peer(target, self._new_parser(), self._clock(),
                                         fixed=True, valid=True)
        except Exception:
            sock.close()
            raise
        return ep

    def _new_parser(self):
        p = mavlink.MAVLink(None, srcSystem=self.sysid, srcComponent=self.compid)
        p.robust_parsing = True
        if self._signing_key is not None:
            self._setup_signing(p)
        return p

    # --- properties ----------------------------------------------------------------

    def sockets(self) -> list[socket.socket]:
        """The endpoints' sockets (to wait on them with the caller's other sockets)."""
        return [ep.sock for ep in self._endpoints]

    @property
    def peers(self) -> list[tuple]:
        """Addresses messages are currently sent to."""
        return [p.addr for ep in self._endpoints for p in ep.peers.values() if p.valid]

    @property
    def mav(self):
        """The pymavlink ``MAVLink`` object whose ``*_encode`` methods build messages."""
        return self._enc

    # --- receive -------------------------------------------------------------------

    def poll(self) -> list:
        """Read what is waiting on every socket and return the parsed messages.

        Never blocks and never raises on received data. Bad data and unknown
        message ids are counted in :attr:`stats` and not returned.
        """
        out: list = []
        now = self._clock()
        for ep in self._endpoints:
            for _ in range(self._max_dgrams):
                try:
                    data, addr = ep.sock.recvfrom(65535)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError as exc:
                    # e.g. ECONNREFUSED from an ICMP port-unreachable: keep reading.
                    self.stats.rx_os_errors += 1
                    if exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK):
                        break
                    continue
                self.stats.rx_datagrams += 1
                self.stats.rx_bytes += len(data)
                self._receive(ep, data, addr, now, out)
            self._expire(ep, now)
        return out

    def _receive(self, ep: _Endpoint, data: bytes, addr: tuple, now: float, out: list) -> None:
        peer = ep.peers.get(addr)
        if peer is None:
            if len(ep.peers) >= self._max_peers:
                self._evict(ep)
            peer = _Peer(addr, self._new_parser(), now)
            ep.peers[addr] = peer
        try:
            msgs = peer.parser.parse_buffer(data) or []
        except Exception:
            # robust parsing should not raise; reset the parser if it ever does
            self.stats.rx_errors += 1
            peer.parser = self._new_parser()
            return
        if peer.parser.buf_len() > 0:
            # A MAVLink frame never spans UDP datagrams: drop the truncated tail
            # so that it cannot swallow the start of the next datagram.
            self.stats.rx_errors += 1
            _reset_parser(peer.parser)
        for m in msgs:
            kind = m.get_type()
            if kind == "BAD_DATA":
                self.stats.rx_errors += 1
                continue
            if kind == "UNKNOWN" or kind.startswith("UNKNOWN_"):
                self.stats.rx_unknown += 1
                continue
            try:
                if m.get_msgbuf()[0] == mavlink.PROTOCOL_MARKER_V1:
                    self.stats.rx_mavlink1 += 1
            except (IndexError, TypeError):
                pass
            peer.last_heard = now
            peer.valid = True
            self.stats.rx_messages += 1
            out.append(m)

    def _evict(self, ep: _Endpoint) -> None:
        learned = [p for p in ep.peers.values() if not p.fixed]
        if learned:
            victim = min(learned, key=lambda p: (p.valid, p.last_heard))
            del ep.peers[victim.addr]
            self.stats.peers_dropped += 1

    def _expire(self, ep: _Endpoint, now: float) -> None:
        stale = [a for a, p in ep.peers.items()
                 if not p.fixed and now - p.last_heard > self._peer_timeout]
        for a in stale:
            del ep.peers[a]
            self.stats.peers_dropped += 1

    # --- send ----------------------------------------------------------------------

    def pack(self, msg) -> bytes:
        """Pack ``msg`` with this link's ids and the next sequence number."""
        buf = msg.pack(self._enc)
        self._enc.seq = (self._enc.seq + 1) % 256
        return buf

    def send(self, msg) -> int:
        """Send one message to every peer; return the number of datagrams sent.

        Never blocks: a full socket buffer or an unreachable peer drops the
        datagram and counts it in ``stats.tx_errors``.
        """
        try:
            buf = self.pack(msg)
        except Exception:
            self.stats.tx_errors += 1
            return 0
        self.stats.tx_messages += 1
        return self.send_bytes(buf)

    def send_bytes(self, buf: bytes) -> int:
        """Send raw bytes to every peer (see :meth:`send`)."""
        sent = 0
        for ep in self._endpoints:
            for peer in list(ep.peers.values()):
                if not peer.valid:
                    continue
                try:
                    ep.sock.sendto(buf, peer.addr)
                    sent += 1
                except OSError:
                    self.stats.tx_errors += 1
        self.stats.tx_datagrams += sent
        return sent

    def close(self) -> None:
        """Close every socket (idempotent)."""
        for ep in self._endpoints:
            try:
                ep.sock.close()
            except OSError:
                pass
        self._endpoints = []

    def __enter__(self) -> "GcsLink":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
