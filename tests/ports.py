"""Free ports and multicast channels for tests that run side by side.

The suite runs in pytest-xdist workers, and other suites may run on the same machine at the
same time: a test that opens a socket or a ``udp_multicast`` bus takes one of these instead
of a fixed number (``tests/conftest.py`` has them as fixtures too).
"""

from __future__ import annotations

import random
import socket

from twin.hardware.emulator_process import PRIVATE_GROUP, PRIVATE_PORTS

# Tries before giving up: thousands of ports are free on any machine that runs the suite.
_TRIES = 200


def udp_port_is_free(port: int) -> bool:
    """Whether no socket on this machine holds UDP ``port``: a bind without SO_REUSEADDR
    fails beside any socket bound to it, the multicast buses' (which share by that option)
    included."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.bind(("", port))
        except OSError:
            return False
    return True


def free_udp_channel() -> str:
    """A ``udp_multicast`` channel ``GROUP:PORT`` no bus here has open: an even port of the
    emulator's private range whose port and port + 1 (the world's stream) are both free."""
    rng = random.SystemRandom()  # not the tests' seeded generators: workers must differ
    for _ in range(_TRIES):
        port = rng.choice(PRIVATE_PORTS)
        if udp_port_is_free(port) and udp_port_is_free(port + 1):
            return f"{PRIVATE_GROUP}:{port}"
    raise RuntimeError(f"no free UDP port pair in {PRIVATE_PORTS} after {_TRIES} tries")


def free_tcp_port(host: str = "127.0.0.1") -> int:
    """A TCP port on ``host`` that the OS reports free (it may be taken again later: bind
    it soon, or pass port 0 to the server where it accepts one)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind((host, 0))
        return int(probe.getsockname()[1])
