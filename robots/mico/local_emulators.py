"""Arm emulators running in this process, by bus: a client on the same process's emulator
can then tell a stopped emulator from a broken link, and say so."""

from __future__ import annotations

import threading
import weakref
from typing import Any, Mapping, Protocol


class _Emulator(Protocol):
    error: BaseException | None


_LOCK = threading.Lock()
_ON_BUS: "weakref.WeakValueDictionary[tuple, Any]" = weakref.WeakValueDictionary()


def bus_key(config: Mapping[str, Any]) -> tuple:
    """What names one bus among ``can.Bus`` keyword arguments."""
    return (config.get("interface"), config.get("channel"), config.get("port"))


def register(config: Mapping[str, Any], emulator: _Emulator) -> None:
    """Records ``emulator`` as the one answering on the bus of ``config``."""
    with _LOCK:
        _ON_BUS[bus_key(config)] = emulator


def stopped_error(config: Mapping[str, Any]) -> BaseException | None:
    """The error that stopped this process's emulator on that bus, or None."""
    with _LOCK:
        emulator = _ON_BUS.get(bus_key(config))
    return None if emulator is None else emulator.error
