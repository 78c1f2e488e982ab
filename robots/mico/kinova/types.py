"""The data types of Kinova's USB command layer, as ctypes structures, and its return codes.

Written from the layout Kinova documents in ``KinovaTypes.h`` and
``Kinova.API.USBCommLayerUbuntu.h`` / ``Kinova.API.USBCommandLayerUbuntu.h`` (shipped with
Kinova's SDK and with kinova-ros, ``kinova_driver/include/kinova/``). Only the types the
MICO backend passes are here. Every field is a 4-byte float, int or enum, so the C layout
has no padding; :data:`SIZES` holds the sizes the layout implies, checked in the tests
against ctypes and against the test library compiled from the same layout.

Angles are Kinova's [deg], angular velocities [deg/s], torques [Nm], currents [A].
"""

from __future__ import annotations

import ctypes

# Return code of every call that succeeded.
NO_ERROR_KINOVA = 1

# The return codes of the two headers (communication layer 1001-1022, 9999; command layer
# 2001-2102), by value: how an error is named in one line.
ERROR_NAMES: dict[int, str] = {
    1: "NO_ERROR_KINOVA",
    666: "UNKNOWN_ERROR",
    1001: "ERROR_LOAD_USB_LIBRARY",
    1002: "ERROR_OPEN_METHOD",
    1003: "ERROR_WRITE_METHOD",
    1004: "ERROR_READ_METHOD",
    1005: "ERROR_READ_INT_METHOD",
    1006: "ERROR_FREE_LIBRARY",
    1007: "ERROR_JACO_CONNECTION",
    1008: "ERROR_CLAIM_INTERFACE",
    1009: "ERROR_UNKNOWN_DEVICE",
    1010: "ERROR_NOT_INITIALIZED",
    1011: "ERROR_LIBUSB_NO_DEVICE",
    1012: "ERROR_LIBUSB_BUSY",
    1013: "ERROR_LIBUSB_NOT_SUPPORTED",
    1014: "ERROR_SENDPACKET_UNKNOWN",
    1015: "ERROR_NO_DEVICE_FOUND",
    1016: "ERROR_OPERATION_INCOMPLETED",
    1017: "ERROR_RS485_INVALID_HANDLE",
    1018: "ERROR_RS485_IO_PENDING",
    1019: "ERROR_RS485_NOT_ENOUGH_MEMORY",
    1020: "ERROR_RS485_TIMEOUT",
    1021: "ERROR_FUNCTION_NOT_ACCESSIBLE",
    1022: "ERROR_COMM_TIMEOUT",
    9999: "ERROR_NACK_RECEIVED",
    2001: "ERROR_INIT_API",
    2002: "ERROR_LOAD_COMM_DLL",
    2003: "JACO_NACK_FIRST",
    2004: "JACO_COMM_FAILED",
    2005: "JACO_NACK_NORMAL",
    2006: "ERROR_INIT_COMM_METHOD",
    2007: "ERROR_CLOSE_METHOD",
    2008: "ERROR_GET_DEVICE_COUNT_METHOD",
    2009: "ERROR_SEND_PACKET_METHOD",
    2010: "ERROR_SET_ACTIVE_DEVICE_METHOD",
    2011: "ERROR_GET_DEVICES_LIST_METHOD",
    2012: "ERROR_SEMAPHORE_FAILED",
    2013: "ERROR_SCAN_FOR_NEW_DEVICE",
    2014: "ERROR_GET_ACTIVE_DEVICE_METHOD",
    2015: "ERROR_OPEN_RS485_ACTIVATE",
    2100: "ERROR_INVALID_PARAM",
    2101: "ERROR_API_NOT_INITIALIZED",
    2102: "ERROR_INIT_DATA_STRUCTURES_METHOD",
}

# Codes that mean the USB link to the arm is gone (unplugged, powered off, claimed by
# another program), as opposed to a call the arm refused.
LINK_ERRORS = frozenset({1003, 1004, 1005, 1007, 1008, 1011, 1012, 1015, 1020, 1022, 2004, 2009})


def error_name(code: int) -> str:
    """``"ERROR_COMM_TIMEOUT (1022)"``; a code the headers do not list is said to be unlisted."""
    return f"{ERROR_NAMES.get(code, 'a code the SDK headers do not list')} ({code})"


# Sizes of KinovaDevice's strings and of GetDevices' array.
SERIAL_LENGTH = 20
MAX_KINOVA_DEVICE = 20
# Actuator slots of AngularInfo (7: the 7-DOF arms); the MICO uses the first six.
MAX_ACTUATORS = 7
# GetAPIVersion's answer: major, minor, release.
API_VERSION_COUNT = 3

# POSITION_TYPE: what a trajectory point's values are.
ANGULAR_POSITION = 2
ANGULAR_VELOCITY = 8
# HAND_MODE: the fingers do not move.
HAND_NOMOVEMENT = 0
# ROBOT_TYPE / KinovaDevice.DeviceType of the 6-DOF MICOs.
MICO_DEVICE_TYPES = {1: "MICO_6DOF_SERVICE", 5: "MICO_6DOF_ASSISTIVE"}


class AngularInfo(ctypes.Structure):
    """One value per actuator: [deg], [deg/s], [Nm] or [A] depending on the call."""

    _fields_ = [(f"Actuator{i}", ctypes.c_float) for i in range(1, MAX_ACTUATORS + 1)]


class FingersPosition(ctypes.Structure):
    _fields_ = [(f"Finger{i}", ctypes.c_float) for i in range(1, 4)]


class CartesianInfo(ctypes.Structure):
    _fields_ = [(name, ctypes.c_float) for name in ("X", "Y", "Z", "ThetaX", "ThetaY", "ThetaZ")]


class AngularPosition(ctypes.Structure):
    """The answer of GetAngularPosition / Velocity / Force / Current."""

    _fields_ = [("Actuators", AngularInfo), ("Fingers", FingersPosition)]


class UserPosition(ctypes.Structure):
    """A trajectory point's target; for ``Type = ANGULAR_VELOCITY`` the actuators' values
    are velocities [deg/s] held for one cycle of the arm's base (10 ms)."""

    _fields_ = [
        ("Type", ctypes.c_int),  # POSITION_TYPE
        ("Delay", ctypes.c_float),
        ("CartesianPosition", CartesianInfo),
        ("Actuators", AngularInfo),
        ("HandMode", ctypes.c_int),  # HAND_MODE
        ("Fingers", FingersPosition),
    ]


class Limitation(ctypes.Structure):
    _fields_ = [
        (f"{kind}Parameter{i}", ctypes.c_float)
        for kind in ("speed", "force", "acceleration")
        for i in range(1, 4)
    ]


class TrajectoryPoint(ctypes.Structure):
    """What SendBasicTrajectory takes, by value."""

    _fields_ = [
        ("Position", UserPosition),
        ("LimitationsActive", ctypes.c_int),
        ("SynchroType", ctypes.c_int),
        ("Limitations", Limitation),
    ]


class TrajectoryFIFO(ctypes.Structure):
    """The base's trajectory FIFO: points waiting, how full it is [%], its size."""

    _fields_ = [
        ("TrajectoryCount", ctypes.c_uint),
        ("UsedPercentage", ctypes.c_float),
        ("MaxSize", ctypes.c_uint),
    ]


class KinovaDevice(ctypes.Structure):
    """One arm found on USB."""

    _fields_ = [
        ("SerialNumber", ctypes.c_char * SERIAL_LENGTH),
        ("Model", ctypes.c_char * SERIAL_LENGTH),
        ("VersionMajor", ctypes.c_int),
        ("VersionMinor", ctypes.c_int),
        ("VersionRelease", ctypes.c_int),
        ("DeviceType", ctypes.c_int),
        ("DeviceID", ctypes.c_int),
    ]


# The sizes the headers' layout implies [bytes] (all fields 4 bytes wide, no padding).
SIZES: dict[str, int] = {
    "AngularInfo": 28,
    "FingersPosition": 12,
    "CartesianInfo": 24,
    "AngularPosition": 40,
    "UserPosition": 76,
    "Limitation": 36,
    "TrajectoryPoint": 120,
    "TrajectoryFIFO": 12,
    "KinovaDevice": 60,
}
STRUCTS: dict[str, type[ctypes.Structure]] = {
    cls.__name__: cls
    for cls in (
        AngularInfo, FingersPosition, CartesianInfo, AngularPosition, UserPosition,
        Limitation, TrajectoryPoint, TrajectoryFIFO, KinovaDevice,
    )
}
