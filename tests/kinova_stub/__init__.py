"""The test stand-in for Kinova's USB command layer: built from kinovastub.c with the
system's C compiler, loaded with ctypes, steered through its ``Stub*`` functions."""

from __future__ import annotations

import ctypes
import shutil
import subprocess
from pathlib import Path

import numpy as np

SOURCE = Path(__file__).with_name("kinovastub.c")
# The codes the stub returns for its failure modes (named in robots.mico.kinova.types).
ERROR_LIBUSB_NO_DEVICE = 1011
ERROR_COMM_TIMEOUT = 1022
ERROR_OPERATION_INCOMPLETED = 1016
ERROR_INVALID_PARAM = 2100


def compiler() -> str | None:
    """The system's C compiler, or None."""
    return shutil.which("cc") or shutil.which("gcc")


def build(folder: Path, *defines: str) -> Path:
    """Compiles the stub into ``folder`` (with ``-D`` each of ``defines``); returns the library's path."""
    cc = compiler()
    if cc is None:
        raise RuntimeError("no C compiler (cc) on PATH")
    out = Path(folder) / "libkinovastub.so"
    subprocess.run(
        [cc, "-shared", "-fPIC", "-O2", "-Wall", "-Werror", *(f"-D{d}" for d in defines),
         "-o", str(out), str(SOURCE), "-lm", "-lpthread"],
        check=True, capture_output=True, text=True,
    )
    return out


class Stub:
    """The stub's steering functions (the same library the backend loads)."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        lib = ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
        self.lib = lib
        lib.StubSetTime.argtypes = [ctypes.c_double]
        lib.StubTime.restype = ctypes.c_double
        lib.StubFail.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_int]
        lib.StubStall.argtypes = [ctypes.c_double]
        lib.StubConsumeHz.argtypes = [ctypes.c_double]
        lib.StubAddDevice.argtypes = [ctypes.c_char_p, ctypes.c_int]
        lib.StubSizeof.argtypes = [ctypes.c_char_p]
        for name in ("StubPoints", "StubRefused", "StubPointTimes", "StubFaultPoint", "StubPointValues"):
            getattr(lib, name).restype = ctypes.c_long
        lib.StubPointTimes.argtypes = [ctypes.POINTER(ctypes.c_double), ctypes.c_long]
        lib.StubPointValues.argtypes = [ctypes.POINTER(ctypes.c_float), ctypes.c_long]
        lib.StubFault.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_long, ctypes.c_double]

    def reset(self) -> None:
        self.lib.StubReset()

    def set_time(self, t: float) -> None:
        """Puts the stub on a manual clock at ``t`` [s] (a negative t: back to the monotonic clock)."""
        self.lib.StubSetTime(float(t))

    def time(self) -> float:
        return self.lib.StubTime()

    def fail(self, function: str, code: int, times: int = -1) -> None:
        """``function`` ("*": every one) returns ``code``, ``times`` times (-1: from now on)."""
        self.lib.StubFail(function.encode(), code, times)

    def stall(self, seconds: float) -> None:
        self.lib.StubStall(seconds)

    def consume_hz(self, hz: float) -> None:
        self.lib.StubConsumeHz(hz)

    def devices(self, *devices: tuple[str, int]) -> None:
        """Replaces the arms on USB by (serial, device type) pairs."""
        self.lib.StubClearDevices()
        for serial, kind in devices:
            self.lib.StubAddDevice(serial.encode(), kind)

    def set_angles(self, deg) -> None:
        self.lib.StubSetAngles((ctypes.c_double * 6)(*deg))

    def angles(self) -> np.ndarray:
        out = (ctypes.c_double * 6)()
        self.lib.StubAngles(out)
        return np.array(out)

    def last_point(self) -> np.ndarray:
        out = (ctypes.c_double * 7)()
        self.lib.StubLastPoint(out)
        return np.array(out)

    def fault(self, kind: str, joint: int, after: int, value: float = 30.0) -> None:
        """From the ``after``-th angle reading on, ``joint`` (0-5) reads wrong: one of
        nan, inf, huge, frozen, jump (by ``value`` deg), block (that call blocks 2 s)."""
        if self.lib.StubFault(kind.encode(), joint, after, value) != 0:
            raise ValueError(f"unknown stub fault {kind!r}")

    @property
    def most_inside(self) -> int:
        """The most calls that were inside the library at once."""
        return int(self.lib.StubMostInside())

    @property
    def fault_point(self) -> int:
        """Points accepted before the fault started (-1: not yet)."""
        return int(self.lib.StubFaultPoint())

    def point_values(self) -> np.ndarray:
        """Every point accepted [deg/s], shape (n, 6)."""
        n = self.points
        out = (ctypes.c_float * (6 * max(1, n)))()
        got = self.lib.StubPointValues(out, n)
        return np.array(out[: 6 * got], dtype=float).reshape(got, 6)

    def point_times(self) -> np.ndarray:
        n = self.points
        out = (ctypes.c_double * max(1, n))()
        got = self.lib.StubPointTimes(out, n)
        return np.array(out[:got])

    @property
    def points(self) -> int:
        return int(self.lib.StubPoints())

    @property
    def refused(self) -> int:
        return int(self.lib.StubRefused())

    @property
    def fifo_count(self) -> int:
        return int(self.lib.StubFifoCount())

    @property
    def state(self) -> dict[str, bool]:
        bits = self.lib.StubState()
        return {k: bool(bits >> i & 1) for i, k in enumerate(("initialized", "active", "control", "angular"))}

    def calls(self) -> list[str]:
        out = ctypes.create_string_buffer(8192)
        self.lib.StubCallLog(out, 8192)
        return [c for c in out.value.decode().split(",") if c]

    def clear_calls(self) -> None:
        self.lib.StubClearLog()

    def active_serial(self) -> str:
        out = ctypes.create_string_buffer(21)
        self.lib.StubActiveSerial(out)
        return out.value.decode()

    def sizeof(self, name: str) -> int:
        return self.lib.StubSizeof(name.encode())
