"""The real arms by backend name, as LeRobot registers its device configs by name.

Each backend is its config (a frozen dataclass deriving from
:class:`~robots.mico.arm.ArmConfig`) and the function that opens its
:class:`~robots.mico.arm.Arm`, registered here with :func:`register_arm`: a new arm is
added here, in one place, and the hardware run (:mod:`twin.hardware.run`) and the command
line's ``--backend`` take it from :data:`ARM_CONFIGS` without knowing it. The arms'
modules load only when an arm is opened (python-can's I/O process, Kinova's library).
"""

from __future__ import annotations

from typing import Any, Callable, TypeVar

from robots.mico.arm import Arm, ArmConfig
from robots.mico.config import CanArmConfig
from robots.mico.errors import ConfigError, UnknownNameError
from robots.mico.kinova.config import KinovaArmConfig

# The registered configs by backend name, in the order they were registered.
ARM_CONFIGS: dict[str, type[ArmConfig]] = {}
# What opens each registered config's arm.
_OPENERS: dict[type[ArmConfig], Callable[[Any], Arm]] = {}

Opener = TypeVar("Opener", bound=Callable[[Any], Arm])


def register_arm(backend: str, config: type[ArmConfig]) -> Callable[[Opener], Opener]:
    """Registers ``config`` as the arm ``backend``, opened by the decorated function
    (``config -> Arm``, not yet connected).

    Raises:
        ConfigError: ``backend`` or ``config`` is registered already.
    """

    def register(open_arm: Opener) -> Opener:
        if backend in ARM_CONFIGS or config in _OPENERS:
            raise ConfigError(f"arm backend {backend!r} ({config.__name__}) is registered already.")
        ARM_CONFIGS[backend] = config
        _OPENERS[config] = open_arm
        return open_arm

    return register


@register_arm("can", CanArmConfig)
def _can_mico(config: CanArmConfig) -> Arm:
    from robots.mico.can_arm import CanMico

    return CanMico(config)


@register_arm("kinova", KinovaArmConfig)
def _kinova_process(config: KinovaArmConfig) -> Arm:
    from robots.mico.kinova.process import KinovaProcess

    return KinovaProcess(config)  # the stream, its checks and its hold in a process of their own


def arm_config(backend: str, **fields: Any) -> ArmConfig:
    """The config of the arm registered as ``backend``, made from ``fields``.

    Raises:
        UnknownNameError: ``backend`` is not registered; the message lists the names that are.
    """
    if backend not in ARM_CONFIGS:
        raise UnknownNameError("arm backend", backend, ARM_CONFIGS)
    return ARM_CONFIGS[backend](**fields)


def open_arm(config: ArmConfig) -> Arm:
    """The arm that ``config`` reaches, not yet connected.

    Raises:
        UnknownNameError: ``config`` is of no registered backend.
    """
    opener = _OPENERS.get(type(config))
    if opener is None:
        raise UnknownNameError("arm config", type(config).__name__, (c.__name__ for c in _OPENERS))
    return opener(config)
