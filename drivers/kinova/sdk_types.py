"""The Kinova Gen2 USB SDK's C types, as ctypes Structures with the SDK's exact layouts.

Layouts (hardware.md section 2): natural alignment, 4-byte floats, ints and enums, so no
padding anywhere. Angles are in degrees and angular velocities in degrees per second, as the
SDK defines them: these types exist only inside the USB backend, which converts to radians.

======================  =====  ==============================================================
struct                  bytes  fields (byte offset)
======================  =====  ==============================================================
AngularInfo             28     Actuator1..Actuator7 (float)
CartesianInfo           24     X, Y, Z (m), ThetaX, ThetaY, ThetaZ (rad, Euler XYZ)
FingersPosition         12     Finger1..Finger3 (float)
AngularPosition         40     Actuators @0, Fingers @28
CartesianPosition       36     Coordinates @0, Fingers @24
UserPosition            76     Type @0, Delay @4, CartesianPosition @8, Actuators @32,
                               HandMode @60, Fingers @64
Limitation              36     speedParameter1..3, forceParameter1..3,
                               accelerationParameter1..3 (float)
TrajectoryPoint         120    Position @0, LimitationsActive @76, SynchroType @80,
                               Limitations @84
KinovaDevice            60     SerialNumber char[20] @0, Model char[20] @20, VersionMajor @40,
                               VersionMinor @44, VersionRelease @48, DeviceType @52,
                               DeviceID @56
======================  =====  ==============================================================
"""

from __future__ import annotations

import ctypes
from enum import IntEnum

MAX_KINOVA_DEVICE = 20
"""Capacity of the array ``GetDevices`` fills."""

JOINT_FIELDS = tuple(f"Actuator{i}" for i in range(1, 8))


class AngularInfo(ctypes.Structure):
    """Seven actuator values (degrees, degrees per second, or Nm depending on the call)."""

    _fields_ = [(name, ctypes.c_float) for name in JOINT_FIELDS]


class CartesianInfo(ctypes.Structure):
    """Position in metres and orientation as Euler XYZ angles in radians."""

    _fields_ = [
        ("X", ctypes.c_float),
        ("Y", ctypes.c_float),
        ("Z", ctypes.c_float),
        ("ThetaX", ctypes.c_float),
        ("ThetaY", ctypes.c_float),
        ("ThetaZ", ctypes.c_float),
    ]


class FingersPosition(ctypes.Structure):
    _fields_ = [
        ("Finger1", ctypes.c_float),
        ("Finger2", ctypes.c_float),
        ("Finger3", ctypes.c_float),
    ]


class AngularPosition(ctypes.Structure):
    _fields_ = [("Actuators", AngularInfo), ("Fingers", FingersPosition)]


class CartesianPosition(ctypes.Structure):
    _fields_ = [("Coordinates", CartesianInfo), ("Fingers", FingersPosition)]


class UserPosition(ctypes.Structure):
    """One position or velocity target. ``Type`` is a POSITION_TYPE, ``HandMode`` a HAND_MODE."""

    _fields_ = [
        ("Type", ctypes.c_int),
        ("Delay", ctypes.c_float),
        ("CartesianPosition", CartesianInfo),
        ("Actuators", AngularInfo),
        ("HandMode", ctypes.c_int),
        ("Fingers", FingersPosition),
    ]


class Limitation(ctypes.Structure):
    """Speed, force and acceleration limits; honoured only by ``SendAdvanceTrajectory``."""

    _fields_ = [
        ("speedParameter1", ctypes.c_float),
        ("speedParameter2", ctypes.c_float),
        ("speedParameter3", ctypes.c_float),
        ("forceParameter1", ctypes.c_float),
        ("forceParameter2", ctypes.c_float),
        ("forceParameter3", ctypes.c_float),
        ("accelerationParameter1", ctypes.c_float),
        ("accelerationParameter2", ctypes.c_float),
        ("accelerationParameter3", ctypes.c_float),
    ]


class TrajectoryPoint(ctypes.Structure):
    """One queued point. A zero-filled point (``TrajectoryPoint()``) is the safe start."""

    _fields_ = [
        ("Position", UserPosition),
        ("LimitationsActive", ctypes.c_int),
        ("SynchroType", ctypes.c_int),
        ("Limitations", Limitation),
    ]


class KinovaDevice(ctypes.Structure):
    _fields_ = [
        ("SerialNumber", ctypes.c_char * 20),
        ("Model", ctypes.c_char * 20),
        ("VersionMajor", ctypes.c_int),
        ("VersionMinor", ctypes.c_int),
        ("VersionRelease", ctypes.c_int),
        ("DeviceType", ctypes.c_int),
        ("DeviceID", ctypes.c_int),
    ]


KinovaDeviceArray = KinovaDevice * MAX_KINOVA_DEVICE


class PositionType(IntEnum):
    """POSITION_TYPE: what a UserPosition's numbers mean."""

    CARTESIAN_POSITION = 1
    ANGULAR_POSITION = 2
    CARTESIAN_VELOCITY = 7
    ANGULAR_VELOCITY = 8


class HandMode(IntEnum):
    """HAND_MODE: what the fingers do with a point. HAND_NOMOVEMENT leaves them alone."""

    HAND_NOMOVEMENT = 0
    POSITION_MODE = 1
    VELOCITY_MODE = 2


class SdkResult(IntEnum):
    """The SDK's return codes that hapex knows by name (every function returns an int)."""

    SUCCESS = 1
    NO_DEVICE_FOUND = 1015
    COMM_LIBRARY_NOT_LOADED = 2002
    API_NOT_INITIALIZED = 2101

    @property
    def message(self) -> str:
        return _MESSAGES[self]


_MESSAGES = {
    SdkResult.SUCCESS: "success",
    SdkResult.NO_DEVICE_FOUND: "no device found",
    SdkResult.COMM_LIBRARY_NOT_LOADED: "comm library not loaded",
    SdkResult.API_NOT_INITIALIZED: "API not initialised",
}


def describe_result(code: int) -> str:
    """``"1015 (no device found)"``; codes hapex does not know: ``"7 (unknown SDK error 7)"``."""
    try:
        return f"{code} ({SdkResult(code).message})"
    except ValueError:
        return f"{code} (unknown SDK error {code})"
