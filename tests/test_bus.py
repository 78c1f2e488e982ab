"""Opening the protocol's bus: udp_multicast channels, hints per interface, two processes."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest

from robots.mico.bus import bus_config, channel_name, split_udp_channel
from robots.mico.can_arm import CanMico
from robots.mico.config import CanArmConfig
from robots.mico.errors import ConfigError, connection_hint

from tests.ports import free_udp_channel

pytestmark = [pytest.mark.timeout(60), pytest.mark.realtime]


@pytest.mark.parametrize(
    "channel, group, port",
    [
        ("239.74.163.2", "239.74.163.2", 43113),
        ("239.74.163.2:45000", "239.74.163.2", 45000),
        ("[ff15::1]:45002", "ff15::1", 45002),
        ("ff15:7079:7468:6f6e:6465:6d6f:6d63:6173", "ff15:7079:7468:6f6e:6465:6d6f:6d63:6173", 43113),
    ],
)
def test_udp_multicast_channels_name_a_group_and_a_port(channel: str, group: str, port: int) -> None:
    assert split_udp_channel(channel) == (group, port)
    config = bus_config("udp_multicast", channel)
    assert config["channel"] == group and config["port"] == port
    assert config["hop_limit"] == 0, "frames never leave this machine"
    assert split_udp_channel(channel_name(config)) == (group, port)


@pytest.mark.parametrize("channel", ["239.74.163.2:0", "239.74.163.2:70000", "239.74.163.2:x"])
def test_a_udp_port_outside_1_to_65535_is_one_clear_error(channel: str) -> None:
    with pytest.raises(ConfigError, match="the port must be a number in 1-65535"):
        split_udp_channel(channel)


@pytest.mark.parametrize("channel", ["garbage", "10.1.1.1:43113", "localhost", "[::1]:45000"])
def test_a_udp_channel_that_is_no_multicast_group_is_refused_before_the_bus_opens(channel: str) -> None:
    with pytest.raises(ConfigError, match="is not an IP multicast group .* e.g. 239.74.163.2:43113"):
        bus_config("udp_multicast", channel)


def test_only_real_buses_get_the_wiring_hint() -> None:
    assert "wiring" in connection_hint("socketcan", "can0", 1_000_000)
    assert "ip link set can0 up" in connection_hint("socketcan", "can0", 1_000_000)
    assert "wiring" in connection_hint("pcan", "PCAN_USBBUS1", 1_000_000)
    for interface in ("virtual", "udp_multicast"):
        assert "wiring" not in connection_hint(interface, "x", 1_000_000)


@pytest.mark.slow
def test_the_client_drives_an_emulator_in_another_process() -> None:
    channel = free_udp_channel()
    script = (
        "import sys\nfrom robots.mico.bus import bus_config\nfrom robots.mico.emulator import ArmEmulator\n"
        f"with ArmEmulator(bus_config('udp_multicast', {channel!r})) as e:\n"
        "    print('ready', flush=True); sys.stdin.read()\n"
        "print(e.commands, flush=True)\n"
    )
    emulator = subprocess.Popen([sys.executable, "-c", script], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert emulator.stdout.readline().strip() == "ready"
        with CanMico(CanArmConfig("udp_multicast", channel, control_dt=0.01)) as arm:
            start = arm.read_state().position
            goal = start + np.deg2rad([3, -3, 3, 5, -5, 5])
            for _ in range(60):
                arm.send_targets(goal)
                arm.read_state()
                time.sleep(0.01)
            moved = arm.read_state().position - start
    finally:
        out, _ = emulator.communicate(timeout=10)
    assert np.all(np.sign(moved) == np.sign(goal - start)) and np.max(np.abs(moved)) > np.deg2rad(2)
    assert int(out.split()[-1]) >= 6 * 50
