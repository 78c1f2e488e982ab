"""Kinova's USB command layer, loaded with ctypes: every call typed, every return code checked.

The command layer is Kinova's C API for its arms over USB (``USBCommandLayerUbuntu.so``,
which loads ``USBCommLayerUbuntu.so`` and libusb-1.0 itself). Its functions take C++
references, which are pointers in the ABI, and some structures by value; both are
declared here. A call that returns anything but ``NO_ERROR_KINOVA`` raises
:class:`~robots.mico.errors.KinovaCallFailed`, naming the code from the headers.

Every call holds one mutex, as kinova-ros's ``KinovaComm`` holds its ``api_mutex_`` around
each API call: the library is not documented as thread-safe, and a shutdown call must never
run while the stream is inside another. The call in progress and when it began are kept
(:attr:`KinovaSdk.in_call`), so a watchdog can see a call that hangs.

The library is named by a path and checked as every other input before it is loaded: a
regular, readable file that is an ELF shared object, loaded by that path (never searched on
the loader's path: a bare name would run whatever library of that name comes first).
"""

from __future__ import annotations

import ctypes
import math
import os
import stat
import threading
import time
from pathlib import Path

from robots.mico.kinova.errors import KinovaCallFailed, KinovaCallHung, KinovaSdkMissing
import robots.mico.kinova.types as t

# The name kinova-ros gives the command layer; a bare name is looked for in the current
# folder only (a path is still a path: nothing is searched on the loader's path).
DEFAULT_LIBRARY = "USBCommandLayerUbuntu.so"
# An ELF file starts with these bytes; e_type 3 (ET_DYN) is a shared object.
ELF_MAGIC = b"\x7fELF"
ET_DYN = 3

# Where to get the library and what the USB device needs, said whenever it cannot be loaded.
SDK_HINT = (
    "get Kinova's SDK for the MICO (Kinova's site, or the x86_64 build in kinova-ros's "
    "kinova_driver/lib/x86_64-linux-gnu/; it needs libusb-1.0) and give --kinova-lib PATH, "
    'and let the USB device in with the udev rule SUBSYSTEM=="usb", ATTR{idVendor}=="22cd", '
    'MODE="0666" (see docs/hardware.md)'
)

_P = ctypes.POINTER
# name: (argument types); every function returns int, the return code (GetDevices: the count).
_PROTOTYPES: dict[str, tuple] = {
    "GetAPIVersion": (_P(ctypes.c_int * t.API_VERSION_COUNT),),
    "InitAPI": (),
    "CloseAPI": (),
    "RefresDevicesList": (),
    "GetDevices": (_P(t.KinovaDevice * t.MAX_KINOVA_DEVICE), _P(ctypes.c_int)),
    "SetActiveDevice": (t.KinovaDevice,),
    "StartControlAPI": (),
    "StopControlAPI": (),
    "SetAngularControl": (),
    "GetAngularPosition": (_P(t.AngularPosition),),
    "GetAngularVelocity": (_P(t.AngularPosition),),
    "GetAngularForce": (_P(t.AngularPosition),),
    "GetAngularCurrent": (_P(t.AngularPosition),),
    "GetGlobalTrajectoryInfo": (_P(t.TrajectoryFIFO),),
    "SendBasicTrajectory": (t.TrajectoryPoint,),
    "EraseAllTrajectories": (),
}


def _elf_problem(f, head: bytes, size: int) -> str:
    """Why the open file is not a whole ELF shared object, or '' if it is one.

    A file cut short must be refused before the loader maps it: touching a mapped page past
    the end of a file is SIGBUS, which kills the process instead of raising.
    """
    if len(head) < 52 or head[:4] != ELF_MAGIC or head[4] not in (1, 2):
        return "not a shared library (no ELF header)"
    wide, order = head[4] == 2, "little" if head[5] == 1 else "big"

    def number(data: bytes, at: int, n: int) -> int:
        return int.from_bytes(data[at:at + n], order)

    e_type = number(head, 16, 2)
    if e_type != ET_DYN:
        return f"an ELF file but not a shared object (e_type {e_type})"
    if wide:
        phoff, shoff = number(head, 32, 8), number(head, 40, 8)
        phentsize, phnum, shentsize, shnum = (number(head, at, 2) for at in (54, 56, 58, 60))
    else:
        phoff, shoff = number(head, 28, 4), number(head, 32, 4)
        phentsize, phnum, shentsize, shnum = (number(head, at, 2) for at in (42, 44, 46, 48))
    ends = [phoff + phentsize * phnum, shoff + shentsize * shnum]
    f.seek(phoff)
    table = f.read(phentsize * phnum)
    for k in range(phnum if len(table) == phentsize * phnum else 0):
        entry = table[k * phentsize:(k + 1) * phentsize]
        offset, filesz = (number(entry, 8, 8), number(entry, 32, 8)) if wide else (number(entry, 4, 4), number(entry, 16, 4))
        ends.append(offset + filesz)
    if max(ends) > size:
        return f"a shared library cut short ({size} bytes of at least {max(ends)})"
    return ""


def check_library(library: str | os.PathLike) -> Path:
    """The command layer's path, checked before anything loads it.

    Raises:
        KinovaSdkMissing: One line saying what the path is and why it is refused.
    """
    text = os.fspath(library)
    if not text:
        raise KinovaSdkMissing(f"--kinova-lib is empty: give the path of Kinova's USBCommandLayerUbuntu.so; {SDK_HINT}.")
    path = Path(text).absolute()
    try:
        info = path.stat()
    except FileNotFoundError:
        raise KinovaSdkMissing(f"Kinova's USB command layer {text!r} does not exist; {SDK_HINT}.") from None
    except OSError as exc:  # a symlink loop, a name too long, a folder not searchable
        raise KinovaSdkMissing(f"Kinova's USB command layer {text!r} cannot be reached ({exc.strerror}); {SDK_HINT}.") from None
    if not stat.S_ISREG(info.st_mode):
        kind = "a folder" if stat.S_ISDIR(info.st_mode) else "a FIFO" if stat.S_ISFIFO(info.st_mode) else "not a regular file"
        raise KinovaSdkMissing(f"Kinova's USB command layer {text!r} is {kind}, not a library file; {SDK_HINT}.")
    try:
        with open(path, "rb") as f:
            head = f.read(64)
            size = os.fstat(f.fileno()).st_size
            reason = _elf_problem(f, head, size)
    except OSError as exc:
        raise KinovaSdkMissing(f"Kinova's USB command layer {text!r} cannot be read ({exc.strerror}); {SDK_HINT}.") from None
    if reason:
        raise KinovaSdkMissing(f"{text!r} is {reason}: not Kinova's USB command layer; {SDK_HINT}.")
    return path


class KinovaSdk:
    """The command layer's functions that the MICO backend uses.

    Args:
        library: Path of the command layer (checked by :func:`check_library`).

    Raises:
        KinovaSdkMissing: The library is refused, cannot be loaded or lacks one of the functions.

    Attributes:
        lock: The mutex every call holds.
        in_call: (function, start time [s] on ``time.monotonic``) of the call in progress, or None.
    """

    def __init__(self, library: str | os.PathLike = DEFAULT_LIBRARY) -> None:
        self.library = str(library)
        self.lock = threading.Lock()
        self.in_call: tuple[str, float] | None = None
        name = str(check_library(library))
        try:
            # RTLD_GLOBAL, as kinova-ros loads it: the command layer opens the comm layer
            # itself, by name, and they share symbols.
            self._lib = ctypes.CDLL(name, mode=ctypes.RTLD_GLOBAL)
        except OSError as exc:
            raise KinovaSdkMissing(
                f"Kinova's USB command layer {name!r} could not be loaded ({exc}); {SDK_HINT}."
            ) from exc
        missing = [n for n in _PROTOTYPES if not hasattr(self._lib, n)]
        if missing:
            raise KinovaSdkMissing(
                f"{name!r} is not Kinova's USB command layer: it lacks {', '.join(missing)}; {SDK_HINT}."
            )
        for fn_name, argtypes in _PROTOTYPES.items():
            fn = getattr(self._lib, fn_name)
            fn.argtypes = argtypes
            fn.restype = ctypes.c_int

    def _raw(self, name: str, *args, wait: float | None = None) -> int:
        """Calls ``name`` holding the mutex, with the call in progress kept in :attr:`in_call`.

        Raises:
            KinovaCallHung: ``wait`` [s] passed and another call still holds the mutex.
        """
        if not self.lock.acquire(timeout=-1 if wait is None else wait):
            busy = self.in_call[0] if self.in_call else "another call"
            raise KinovaCallHung(
                f"Kinova's {name} was not called: the SDK is still inside {busy} after {wait * 1e3:.0f} ms.", busy
            )
        try:
            self.in_call = (name, time.monotonic())
            return getattr(self._lib, name)(*args)
        finally:
            self.in_call = None
            self.lock.release()

    def call(self, name: str, *args, wait: float | None = None) -> None:
        """Calls ``name``; raises :class:`KinovaCallFailed` unless it returns NO_ERROR_KINOVA.

        Args:
            wait: Longest wait for the mutex [s] (None: as long as it takes).
        """
        code = self._raw(name, *args, wait=wait)
        if code != t.NO_ERROR_KINOVA:
            raise KinovaCallFailed(name, code)

    def api_version(self) -> tuple[int, int, int]:
        """The command layer's version (major, minor, release); works before InitAPI."""
        version = (ctypes.c_int * t.API_VERSION_COUNT)()
        self.call("GetAPIVersion", ctypes.byref(version))
        return tuple(version)  # type: ignore[return-value]

    def devices(self) -> list[t.KinovaDevice]:
        """The arms on USB (RefresDevicesList, then GetDevices)."""
        self.call("RefresDevicesList")
        found = (t.KinovaDevice * t.MAX_KINOVA_DEVICE)()
        result = ctypes.c_int(t.NO_ERROR_KINOVA)
        count = self._raw("GetDevices", ctypes.byref(found), ctypes.byref(result))
        if result.value != t.NO_ERROR_KINOVA:
            raise KinovaCallFailed("GetDevices", result.value)
        return [found[i] for i in range(max(0, min(count, t.MAX_KINOVA_DEVICE)))]

    def angular(self, name: str) -> t.AngularPosition:
        """One of GetAngularPosition / Velocity / Force / Current."""
        answer = t.AngularPosition()
        self.call(name, ctypes.byref(answer))
        return answer

    def fifo(self) -> t.TrajectoryFIFO:
        answer = t.TrajectoryFIFO()
        self.call("GetGlobalTrajectoryInfo", ctypes.byref(answer))
        return answer

    def send_velocity(self, deg_s: "list[float]") -> None:
        """One angular-velocity trajectory point [deg/s] (held by the base for 10 ms).

        The one place points are built: a non-finite velocity is never handed to the library.
        """
        if not all(map(math.isfinite, deg_s)):
            raise AssertionError(f"a non-finite velocity point reached the SDK's point builder: {list(deg_s)}")
        point = t.TrajectoryPoint()  # zeroed: no delay, no limitations, fingers still
        point.Position.Type = t.ANGULAR_VELOCITY
        point.Position.HandMode = t.HAND_NOMOVEMENT
        for i, value in enumerate(deg_s):
            setattr(point.Position.Actuators, f"Actuator{i + 1}", value)
        self.call("SendBasicTrajectory", point)
