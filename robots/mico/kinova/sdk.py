"""Kinova's USB command layer, loaded with ctypes: every call typed, every return code checked.

The command layer is Kinova's C API for its arms over USB (``USBCommandLayerUbuntu.so``,
which loads ``USBCommLayerUbuntu.so`` and libusb-1.0 itself). Its functions take C++
references, which are pointers in the ABI, and some structures by value; both are
declared here. A call that returns anything but ``NO_ERROR_KINOVA`` raises
:class:`~robots.mico.errors.KinovaCallFailed`, naming the code from the headers.
"""

from __future__ import annotations

import ctypes
import os
from pathlib import Path

from robots.mico.kinova.errors import KinovaCallFailed, KinovaSdkMissing
import robots.mico.kinova.types as t

# The name kinova-ros gives the command layer; found on the loader's path (LD_LIBRARY_PATH,
# ldconfig's cache), as kinova-ros finds it.
DEFAULT_LIBRARY = "USBCommandLayerUbuntu.so"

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


class KinovaSdk:
    """The command layer's functions that the MICO backend uses.

    Args:
        library: Path of the command layer, or a bare name for the loader's path.

    Raises:
        KinovaSdkMissing: The library cannot be loaded or lacks one of the functions.
    """

    def __init__(self, library: str | os.PathLike = DEFAULT_LIBRARY) -> None:
        self.library = str(library)
        name = self.library
        if os.sep in name and not Path(name).exists():
            raise KinovaSdkMissing(f"Kinova's USB command layer {name!r} does not exist; {SDK_HINT}.")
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

    def call(self, name: str, *args) -> None:
        """Calls ``name``; raises :class:`KinovaCallFailed` unless it returns NO_ERROR_KINOVA."""
        code = getattr(self._lib, name)(*args)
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
        count = self._lib.GetDevices(ctypes.byref(found), ctypes.byref(result))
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
        """One angular-velocity trajectory point [deg/s] (held by the base for 10 ms)."""
        point = t.TrajectoryPoint()  # zeroed: no delay, no limitations, fingers still
        point.Position.Type = t.ANGULAR_VELOCITY
        point.Position.HandMode = t.HAND_NOMOVEMENT
        for i, value in enumerate(deg_s):
            setattr(point.Position.Actuators, f"Actuator{i + 1}", value)
        self.call("SendBasicTrajectory", point)
