"""Opening the python-can bus of the MICO's protocol, for the PC and the emulator alike.

One function turns an interface, a channel and a bitrate into ``can.Bus`` arguments, so the
client (:class:`~robots.mico.can_arm.CanMico`) and the emulator open the same bus from the
same words. Two interfaces get help:

* ``udp_multicast`` (python-can's CAN over UDP multicast; crosses processes without a
  kernel module): the channel is ``GROUP`` or ``GROUP:PORT`` (IPv6: ``[GROUP]:PORT``).
  The port, not the group, keeps buses apart: on Linux a socket on a port hears every
  group joined on that port. The TTL is 0 unless given, so frames never leave this machine.
* ``virtual``: reaches only the same process.
"""

from __future__ import annotations

import ipaddress
import time
from typing import Any

import can

from robots.errors import UnknownNameError
from robots.mico.errors import CanConnectionError, ConfigError

UDP_MULTICAST = "udp_multicast"
# python-can's default port of the udp_multicast interface.
UDP_DEFAULT_PORT = 43113

# Classical CAN bit rates [bit/s]: ISO 11898 stops at 1 Mbit/s; below 5 kbit/s no adapter goes.
MIN_BITRATE = 5_000
MAX_BITRATE = 1_000_000


def split_udp_channel(channel: str) -> tuple[str, int]:
    """Splits a ``udp_multicast`` channel ``GROUP[:PORT]`` (IPv6 ``[GROUP]:PORT``).

    Raises:
        ConfigError: If the group is not an IP multicast address or the port not a number
            in 1-65535.
    """
    if channel.startswith("["):
        group, _, rest = channel[1:].partition("]")
        port_text = rest[1:] if rest.startswith(":") else ""
    elif channel.count(":") == 1:
        group, port_text = channel.split(":")
    else:
        group, port_text = channel, ""
    try:
        multicast = ipaddress.ip_address(group).is_multicast
    except ValueError:  # a host name or garbage: python-can would fail with a resolver error
        multicast = False
    if not multicast:
        raise ConfigError(
            f"udp_multicast channel {channel!r}: {group!r} is not an IP multicast group "
            "(224.0.0.0-239.255.255.255 or ff00::/8); give GROUP, GROUP:PORT or [IPv6 GROUP]:PORT, "
            "e.g. 239.74.163.2:43113."
        )
    if not port_text:
        return group, UDP_DEFAULT_PORT
    if not (port_text.isascii() and port_text.isdigit()) or not 0 < int(port_text) < 65536:
        raise ConfigError(
            f"udp_multicast channel {channel!r}: the port must be a number in 1-65535 "
            "(GROUP, GROUP:PORT or [IPv6 GROUP]:PORT, e.g. 239.74.163.2:43113)."
        )
    return group, int(port_text)


def bus_config(interface: str, channel: str, bitrate: int = 1_000_000, **kwargs: Any) -> dict[str, Any]:
    """The ``can.Bus`` keyword arguments for ``interface`` and ``channel``.

    Args:
        interface: python-can interface name, e.g. ``"socketcan"``, ``"udp_multicast"``.
        channel: Channel on that interface.
        bitrate: Bus bitrate [bit/s] (ignored by the virtual and UDP interfaces).
        **kwargs: Further ``can.Bus`` arguments; they win over the defaults here.
    """
    if interface not in can.interfaces.VALID_INTERFACES:  # python-can's error would get wiring advice
        raise UnknownNameError("CAN interface", interface, can.interfaces.VALID_INTERFACES)
    config: dict[str, Any] = {"interface": interface, "channel": channel, "bitrate": bitrate}
    if interface == UDP_MULTICAST:
        group, port = split_udp_channel(channel)
        config.update(channel=group, port=port, hop_limit=0, fd=False)
    config.update(kwargs)
    return config


def channel_name(config: dict[str, Any]) -> str:
    """The channel as a user writes it (``GROUP:PORT`` for udp_multicast)."""
    channel = str(config.get("channel"))
    if config.get("interface") != UDP_MULTICAST or "port" not in config:
        return channel
    return f"[{channel}]:{config['port']}" if ":" in channel else f"{channel}:{config['port']}"


def open_bus(config: dict[str, Any]) -> can.BusABC:
    """Opens ``can.Bus(**config)``, any failure a :class:`CanConnectionError` with a hint."""
    try:
        return can.Bus(**config)
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        raise CanConnectionError(
            f"cannot open the CAN bus ({exc})",
            str(config.get("interface")),
            channel_name(config),
            int(config.get("bitrate", 1_000_000)),
        ) from exc


def frames_heard(config: dict[str, Any], seconds: float) -> int:
    """The frames others send on the bus of ``config`` within ``seconds`` [s], while this
    process sends nothing: more than none means another arm or PC is on the channel."""
    heard = 0
    with open_bus(config) as bus:
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            if bus.recv(timeout=left) is not None:
                heard += 1
    return heard


# The interpreter's thread switch interval for a process that talks CAN [s]: a thread that
# waits for the interpreter gets it after at most this much of another thread's Python
# code (Python's default is 5 ms), so the CAN reader thread waits less behind the busy main
# thread (its pauses before and after: docs/speed.md).
IO_SWITCH_INTERVAL = 0.001


def favour_io_threads() -> None:
    """Sets this process's thread switch interval to :data:`IO_SWITCH_INTERVAL`."""
    import sys

    sys.setswitchinterval(IO_SWITCH_INTERVAL)


# SCHED_FIFO priority of a CAN I/O thread that asks for it (1-99; low: above every normal
# thread, below the kernel's own real-time work).
REALTIME_PRIORITY = 10


def make_this_thread_realtime() -> bool:
    """Puts the calling thread (only it) in SCHED_FIFO at :data:`REALTIME_PRIORITY`.

    For a thread that sleeps almost always and must wake on time: the CAN I/O of the PC,
    the emulated gateway's loop. It needs root or CAP_SYS_NICE; without them nothing
    changes.

    Returns:
        True if the thread now runs real-time.
    """
    import os

    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(REALTIME_PRIORITY))
    except (AttributeError, OSError):
        return False
    return True
