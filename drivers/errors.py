"""Exceptions raised by the drivers (standalone: no hapex import)."""

from __future__ import annotations


class DriverError(Exception):
    """Root of every driver error."""


class DeviceNotFound(DriverError):
    """The named device (port, SDK library, USB device) is not there."""


class DevicePermissionError(DriverError):
    """The device exists but this user may not open it."""


class DeviceBusy(DriverError):
    """Another process owns the device."""


class DeviceLost(DriverError):
    """The device vanished while in use."""


class ProtocolError(DriverError):
    """The device answered with something the protocol does not allow."""


class StaleStream(DriverError):
    """No valid sample arrived within the allowed time."""


class NotSupported(DriverError):
    """The requested backend cannot exist from public facts (for example Kinova Gen2 CAN)."""
