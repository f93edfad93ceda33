"""A small non-blocking MAVLink-over-UDP endpoint for the SITL <-> autopilot link.

Every datagram is parsed on its own (a truncated packet cannot spoil the next
one); bad CRCs, unknown ids and random bytes are counted, never raised. The
bytes are MAVLink 2 exactly as pymavlink packs them (with sequence numbers),
through the precompiled codec of :mod:`mavlink_contract.wire`.
"""

from __future__ import annotations

import os
import select
import socket
import time

from pymavlink.dialects.v20 import common as mavlink

from mavlink_contract.wire import FastEncoder, LightDecoder


class MavUdp:
    """``bind`` to listen or ``remote`` to send to a fixed address.

    A listening endpoint locks onto the first address that sends it a message
    ``accept_peer(msg)`` accepts (default: any valid message) and from then on
    ignores every other sender (counted in ``foreign``), so stray traffic cannot
    take the link over.
    """

    def __init__(self, sysid: int, compid: int, bind: tuple[str, int] | None = None,
                 remote: tuple[str, int] | None = None, accept_peer=None, clock=None):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.sock.bind(bind if bind is not None else ("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.remote = tuple(remote[:2]) if remote is not None else None
        self._learn = remote is None   # a listening endpoint locks onto its peer
        self._accept_peer = accept_peer or (lambda msg: True)
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)   # builds the messages
        self._encoder = FastEncoder(sysid, compid)
        self._decoder = LightDecoder()
        self._poll = select.poll()
        self._poll.register(self.sock, select.POLLIN)
        self.rx_packets = 0
        self.rx_errors = 0
        self.foreign = 0
        self.last_rx = 0.0
        self.clock = clock     # a runtime.profiling.StageClock: laps "wait", "io" (syscalls), "codec"

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def wait(self, timeout: float, spin_s: float = 0.0) -> bool:
        """True once a datagram is waiting, False after ``timeout`` seconds without one.

        ``spin_s`` polls the socket without sleeping for that long (bounded, and only
        what the caller asks: in lockstep, while the peer's answer is due) before
        sleeping in ``poll``, yielding the processor to any other runnable process
        between two polls: on a busy machine a spinning process would take the
        core its peer needs.
        """
        poll = self._poll.poll
        if poll(0):
            return True
        if spin_s > 0.0:
            clock, yield_cpu = time.perf_counter, os.sched_yield
            end = clock() + min(spin_s, timeout)
            while clock() < end:
                if poll(0):
                    return True
                yield_cpu()
            timeout -= spin_s
        return bool(timeout > 0.0 and poll(timeout * 1e3))

    def recv(self, timeout: float = 0.0, max_datagrams: int = 2000, spin_s: float = 0.0) -> list:
        """Messages from the datagrams waiting (waiting up to ``timeout`` for the first, see :meth:`wait`)."""
        out = []
        clock = self.clock
        if timeout > 0 and not self.wait(timeout, spin_s):
            if clock is not None:
                clock.lap("wait")
            return out
        if clock is not None:
            clock.lap("wait")
        sock, decoder, waiting = self.sock, self._decoder, self._poll.poll
        for _ in range(max_datagrams):
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self.rx_errors += 1
                break
            if clock is not None:
                clock.lap("io")
            if self.remote is not None and addr[:2] != self.remote:
                self.foreign += 1
                continue
            rejected = decoder.rejected
            good = decoder.parse(data)        # never raises; garbage is counted
            self.rx_errors += decoder.rejected - rejected
            if clock is not None:
                clock.lap("codec")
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
            if not waiting(0):                # none left: a poll costs half a recvfrom refused with EAGAIN
                break
        if clock is not None:
            clock.lap("io")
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
        clock = self.clock
        pack = self._encoder.pack
        packets = [pack(m) for m in msgs]
        if clock is not None:
            clock.lap("codec")
        buf = b""
        for packet in packets:
            if buf and len(buf) + len(packet) > max_datagram:
                self._sendto(buf)
                buf = b""
            buf += packet
        if buf:
            self._sendto(buf)
        if clock is not None:
            clock.lap("io")

    def _sendto(self, data: bytes) -> None:
        try:
            self.sock.sendto(data, self.remote)
        except (BlockingIOError, OSError):
            pass

    def close(self) -> None:
        self.sock.close()
