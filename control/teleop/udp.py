"""Commands from the network: UDP datagrams in the format of ``PROTOCOL.md``."""

from __future__ import annotations

import collections
import socket
import struct
import sys
import time

import numpy as np

from control.errors import InputError
from control.teleop.live import HOLD_AFTER, LiveHuman
from control.teleop.protocol import (
    DROP_REASONS,
    MalformedPacket,
    decode_command,
    is_newer,
)

_MAX_DATAGRAM = 65536  # larger than any UDP payload, so an oversized datagram is seen whole
# Linux's SO_RXQ_OVFL (asm-generic/socket.h; Python's socket module does not name it): once
# set, a datagram read after the kernel dropped some for a full receive buffer carries the
# socket's running count of them in its ancillary data, a native uint32.
SO_RXQ_OVFL = 40
_DROP_COUNT = struct.Struct("=I")


class UdpHuman(LiveHuman):
    """Listens for command datagrams; the freshest valid one is the human's command.

    A datagram that is malformed, out of range or older than the last one accepted
    (by its sequence number) is dropped and counted by reason (:attr:`dropped`), never
    applied. On Linux the datagrams the kernel dropped before they were read (the
    socket's buffer full) are counted too (:attr:`kernel_dropped`; None elsewhere). After ``hold_after`` [s] without a valid datagram any sequence number is
    accepted again, so a sender that restarts from 0 takes over.

    Args:
        port: UDP port to listen on; 0 picks a free one (see :attr:`address`).
        host: Address to listen on: ``"127.0.0.1"`` for this machine only, ``"0.0.0.0"``
            (or ``"::"``) for senders on other machines.
        hold_after: Silence [s] after which the hand holds its pose.

    Raises:
        InputError: If the address cannot be listened on (in use, unknown host).
    """

    def __init__(self, port: int, host: str = "127.0.0.1", hold_after: float = HOLD_AFTER) -> None:
        if not (isinstance(port, int) and 0 <= port <= 65535):
            raise InputError(f"UDP port must be an integer in [0, 65535] (0: any free port), got {port!r}.")
        super().__init__(hold_after)
        sock = None
        try:
            family, _, _, _, sockaddr = socket.getaddrinfo(
                host, port, type=socket.SOCK_DGRAM, flags=socket.AI_PASSIVE
            )[0]
            sock = socket.socket(family, socket.SOCK_DGRAM)
            sock.bind(sockaddr)
        except OSError as exc:
            if sock is not None:
                sock.close()
            super().close()
            raise InputError(
                f"Cannot listen for UDP on {host}:{port}: {exc}. "
                "Choose another address or port (0: any free port)."
            ) from exc
        sock.setblocking(False)
        self.kernel_dropped: int | None = None
        if sys.platform.startswith("linux"):
            try:
                sock.setsockopt(socket.SOL_SOCKET, SO_RXQ_OVFL, 1)
                self.kernel_dropped = 0
            except OSError:
                pass  # a kernel without it: its drops stay uncounted (None)
        self._sock = sock
        self.address: tuple[str, int] = sock.getsockname()[:2]
        self.received = 0
        self.accepted = 0
        self.dropped: collections.Counter[str] = collections.Counter({r: 0 for r in DROP_REASONS})
        self.sender: tuple[str, int] | None = None
        self._seq: int | None = None
        self._accepted_ns: int | None = None
        self.start_reader(sock.fileno())

    @property
    def source(self) -> str:
        return f"udp {self.address[0]}:{self.address[1]}"

    @property
    def dropped_total(self) -> int:
        return sum(self.dropped.values())

    def details(self) -> str:
        kernel = f", {self.kernel_dropped} dropped by the kernel" if self.kernel_dropped else ""
        return f"{self.dropped_total} dropped{kernel}"

    def counts(self) -> dict[str, int]:
        """Datagrams received, accepted, dropped by each reason (:data:`DROP_REASONS`) and,
        where the socket reports them, dropped by the kernel unread (``kernel_dropped``)."""
        kernel = {} if self.kernel_dropped is None else {"kernel_dropped": self.kernel_dropped}
        return {"received": self.received, "accepted": self.accepted, **self.dropped, **kernel}

    def on_readable(self) -> None:
        while True:  # drain: several datagrams may wait; each is judged on its own
            try:
                data, ancillary, _, sender = self._sock.recvmsg(_MAX_DATAGRAM, socket.CMSG_SPACE(_DROP_COUNT.size))
            except BlockingIOError:
                return
            now = time.monotonic_ns()
            self.received += 1
            for level, kind, value in ancillary:
                if level == socket.SOL_SOCKET and kind == SO_RXQ_OVFL and len(value) >= _DROP_COUNT.size:
                    self.kernel_dropped = _DROP_COUNT.unpack_from(value)[0]
            try:
                command = decode_command(data)
            except MalformedPacket as exc:
                self.dropped[exc.reason] += 1
                continue
            fresh_sender = self._accepted_ns is None or now - self._accepted_ns > self.hold_after * 1e9
            if not fresh_sender and not is_newer(command.seq, self._seq):
                self.dropped["stale"] += 1
                continue
            self._seq, self._accepted_ns = command.seq, now
            self.accepted += 1
            self.sender = sender[:2]
            self.submit(np.array([command.roll, command.pitch]), now)

    def close(self) -> None:
        super().close()
        self._sock.close()
