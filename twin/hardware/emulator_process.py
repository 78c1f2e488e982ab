"""The emulated setup of ``--emulate-arm``: ``twin emulate-arm --world BOARD`` in a process of its own.

The stand-in world (arm, board, ball, person; :class:`~twin.hardware.world.WorldStandIn`)
plays hardware that the PC does not run, so it never shares the run's interpreter: a PPO
update, the tracker or rendering in the run cannot delay the emulated gateway's frames,
as they could not delay the real one's. The run reaches it over a bus that crosses
processes; python-can's virtual bus does not, so a run asked for ``--can-interface
virtual`` talks to its emulator over a private ``udp_multicast`` bus instead (TTL 0, a port
of its own: no frame leaves this machine, no other run hears it). The emulator's process
ends with the run (``--exit-with-parent``), and says on the run's stderr what stopped it if
it failed.
"""

from __future__ import annotations

import dataclasses
import random
import signal
import subprocess
import sys
import tempfile
from typing import IO

from robots.mico.bus import UDP_MULTICAST

# The multicast group of the private buses (the CAN bus's group of docs/hardware.md).
PRIVATE_GROUP = "239.74.163.2"
# Even ports only: the world's stream takes the port above the bus's.
PRIVATE_PORTS = range(40000, 60000, 2)


def emulated_bus(interface: str, channel: str) -> tuple[str, str]:
    """The bus a run and its emulator process share: the one asked for, or for ``virtual``
    (one process only) a private ``udp_multicast`` channel."""
    if interface != "virtual":
        return interface, channel
    return UDP_MULTICAST, f"{PRIVATE_GROUP}:{random.SystemRandom().choice(PRIVATE_PORTS)}"


@dataclasses.dataclass
class EmulatorProcess:
    """``twin emulate-arm --world BOARD`` for one run, in a process and session of its own.

    Attributes:
        interface: The bus's python-can interface.
        channel: The bus's channel.
        process: The running command.
    """

    interface: str
    channel: str
    process: subprocess.Popen
    log: IO[str]

    @classmethod
    def start(
        cls, interface: str, channel: str, bitrate: int, board: str, human: str, seed: int, realtime: bool
    ) -> "EmulatorProcess":
        interface, channel = emulated_bus(interface, channel)
        log = tempfile.TemporaryFile(mode="w+")
        argv = [
            sys.executable, "-m", "cli.main", "emulate-arm", "--can-interface", interface,
            "--can-channel", channel, "--bitrate", str(bitrate), "--world", board, "--human", human,
            "--seed", str(seed), "--realtime" if realtime else "--no-realtime", "--exit-with-parent",
        ]
        process = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=log, stderr=log, start_new_session=True)
        return cls(interface, channel, process, log)

    def stop(self) -> None:
        """Stops the process; says on stderr what stopped it if it failed. Idempotent."""
        process = self.process
        if process.poll() is None:
            process.terminate()
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        if self.log.closed:
            return
        self.log.seek(0)
        lines = self.log.read().strip().splitlines()
        self.log.close()
        if process.returncode not in (0, -signal.SIGTERM) and lines:
            print(f"twin run: the emulator's process: {lines[-1]}", file=sys.stderr)
