"""The real arms are registered by name: a config, and what opens its arm."""

from __future__ import annotations

import dataclasses
import uuid

import pytest

from cli import main as cli
from robots.mico.arm import Arm, ArmConfig
from robots.mico.arm_configs import ARM_CONFIGS, arm_config, open_arm, register_arm
from robots.mico.errors import ConfigError, UnknownNameError


def test_the_registered_backends_are_the_can_and_the_kinova_arm():
    assert list(ARM_CONFIGS) == ["can", "kinova"]


def test_each_registered_config_opens_an_arm_of_its_own_backend_not_yet_connected(stub_path):
    fields = {
        "can": {"interface": "virtual", "channel": f"h33b-{uuid.uuid4().hex[:8]}"},
        "kinova": {"library": stub_path},
    }
    assert set(fields) == set(ARM_CONFIGS), "a new backend needs its case here"
    for backend, given in fields.items():
        arm = open_arm(arm_config(backend, **given))
        assert isinstance(arm, Arm) and arm.backend == backend and not arm.is_connected


def test_an_unknown_backend_is_one_line_naming_the_registered_ones():
    with pytest.raises(UnknownNameError) as info:
        arm_config("ur5", interface="can0")
    assert str(info.value) == "Unknown arm backend 'ur5'. Valid arm backends: can, kinova."


def test_only_an_arm_on_a_can_bus_can_have_the_emulator_stand_in_for_it(stub_path):
    can = arm_config("can", interface="udp_multicast", channel="239.74.163.2:43113")
    assert can.bus["interface"] == "udp_multicast" and can.bus["port"] == 43113
    assert arm_config("kinova", library=stub_path).bus is None


@dataclasses.dataclass(frozen=True)
class _TwinArmConfig(ArmConfig):
    control_dt: float = 0.05


def test_a_new_arm_is_one_registration_and_its_name_is_taken_once(monkeypatch):
    monkeypatch.setattr("robots.mico.arm_configs.ARM_CONFIGS", dict(ARM_CONFIGS))
    monkeypatch.setattr("robots.mico.arm_configs._OPENERS", {})
    opened = []
    register_arm("twin", _TwinArmConfig)(lambda config: opened.append(config) or "the arm")
    assert open_arm(arm_config("twin")) == "the arm" and opened == [_TwinArmConfig()]
    with pytest.raises(ConfigError, match="arm backend 'can' .* is registered already"):
        register_arm("can", _TwinArmConfig)(lambda config: None)


def test_a_config_of_no_registered_backend_opens_no_arm():
    with pytest.raises(UnknownNameError, match=r"Unknown arm config '_TwinArmConfig'\. Valid .*CanArmConfig"):
        open_arm(_TwinArmConfig())


def test_twin_run_offers_the_twin_and_the_registered_backends(capsys):
    with pytest.raises(SystemExit):
        cli.main(["run", "--backend", "ur5"])
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert "argument --backend: invalid choice: 'ur5'" in last
    assert last.replace("'", "").endswith("(choose from sim, can, kinova)")  # quoted or not, by Python version
