"""A small non-blocking MAVLink-over-UDP endpoint for the SITL <-> autopilot link.

Every datagram is parsed on its own (a truncated packet cannot spoil the next
one); bad CRCs, unknown ids and random bytes are counted, never raised. The
bytes are MAVLink 2 exactly as pymavlink packs them (with sequence numbers),
through the precompiled codec of :mod:`mavlink_contract.wire`.
"""

from __future__ import annotations

import select
import socket
import time

from pymavlink.dialects.v20 import common as mavlink

from mavlink_contract.wire import FastDecoder, FastEncoder


class MavUdp:
    """``bind`` to listen or ``remote`` to send to a fixed address.

    A listening endpoint locks onto the first address that sends it a message
    ``accept_peer(msg)`` accepts (default: any valid message) and from then on
    ignores every other sender (counted in ``foreign``), so stray traffic cannot
    take the link over.
    """

    def __init__(self, sysid: int, compid: int, bind: tuple[str, int] | None = None,
                 remote: tuple[str, int] | None = None, accept_peer=None):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind(bind if bind is not None else ("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.remote = remote
        self._learn = remote is None   # a listening endpoint locks onto its peer
        self._accept_peer = accept_peer or (lambda msg: True)
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)   # builds the messages
        self._encoder = FastEncoder(sysid, compid)
        self._decoder = FastDecoder()
        self.rx_packets = 0
        self.rx_errors = 0
        self.foreign = 0
        self.last_rx = 0.0

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def recv(self, timeout: float = 0.0, max_datagrams: int = 2000, spin_s: float = 0.0) -> list:
        """Messages from the datagrams waiting (waiting up to ``timeout`` for the first).

        ``spin_s`` polls the socket without sleeping for that long before blocking in
        ``select``: in lockstep the peer answers within a fraction of a millisecond,
        and a sleeping process takes longer than that to be woken.
        """
        out = []
        if timeout > 0:
            end = time.perf_counter() + min(spin_s, timeout)
            ready = select.select([self.sock], [], [], 0)[0]
            while not ready and time.perf_counter() < end:
                ready = select.select([self.sock], [], [], 0)[0]
            if not ready:
                ready, _, _ = select.select([self.sock], [], [], max(0.0, timeout - spin_s))
            if not ready:
                return out
        for _ in range(max_datagrams):
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self.rx_errors += 1
                break
            if self.remote is not None and addr[:2] != tuple(self.remote[:2]):
                self.foreign += 1
                continue
            rejected = self._decoder.rejected
            good = self._decoder.parse(data)        # never raises; garbage is counted
            self.rx_errors += self._decoder.rejected - rejected
            if self._learn:
                if not any(self._accept_peer(m) for m in good):
                    self.foreign += len(good)
                    continue
                self.remote = addr[:2]
                self._learn = False
            if good:
                self.rx_packets += len(good)
                self.last_rx = time.monotonic()
                out.extend(good)
        return out

    def send(self, msg) -> None:
        """Pack and send to the remote; silently drops if nobody is known or the buffer is full."""
        if self.remote is None:
            return
        try:
            self.sock.sendto(self._encoder.pack(msg), self.remote)
        except (BlockingIOError, OSError):
            pass

    def send_many(self, msgs, max_datagram: int = 1400) -> None:
        """Send several messages packed back to back in as few datagrams as fit (as ArduPilot does)."""
        if self.remote is None:
            return
        buf = bytearray()
        for m in msgs:
            packet = self._encoder.pack(m)
            if buf and len(buf) + len(packet) > max_datagram:
                self._sendto(bytes(buf))
                buf = bytearray()
            buf += packet
        if buf:
            self._sendto(bytes(buf))

    def _sendto(self, data: bytes) -> None:
        try:
            self.sock.sendto(data, self.remote)
        except (BlockingIOError, OSError):
            pass

    def close(self) -> None:
        self.sock.close()
