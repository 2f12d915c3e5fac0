"""Arm backends by name, as python-can picks its interfaces: ``mock``, ``kinova-usb``,
``kinova-can``. Each backend module is imported only when it is asked for, so the mock never
needs the SDK and the USB backend never needs the simulator.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from drivers.errors import NotSupported
from drivers.kinova.arm import Arm

ARM_BACKENDS = ("mock", "kinova-usb", "kinova-can")


class UnknownBackend(NotSupported):
    """No arm backend has this name."""


def _mock(serial_number: str, sdk_dir: str | Path | None) -> Arm:
    from drivers.kinova.mock import MockArm

    return MockArm()


def _kinova_usb(serial_number: str, sdk_dir: str | Path | None) -> Arm:
    from drivers.kinova.usb import KinovaUsbArm

    return KinovaUsbArm(serial_number=serial_number, sdk_dir=sdk_dir)


def _kinova_can(serial_number: str, sdk_dir: str | Path | None) -> Arm:
    from drivers.kinova.can import KinovaCanArm

    return KinovaCanArm()


_FACTORIES: dict[str, Callable[[str, str | Path | None], Arm]] = {
    "mock": _mock,
    "kinova-usb": _kinova_usb,
    "kinova-can": _kinova_can,
}


def create_arm(name: str, serial_number: str = "", sdk_dir: str | Path | None = None) -> Arm:
    """A new, unconnected arm of backend ``name`` (call ``connect()`` or use ``with``).

    ``serial_number`` picks one of several USB arms; ``sdk_dir`` overrides
    ``HAPEX_KINOVA_SDK_DIR``. ``kinova-can`` raises ``NotSupported`` (no public protocol).
    """
    key = getattr(name, "value", name)  # accept hapex.config.ArmDriver members too
    factory = _FACTORIES.get(str(key))
    if factory is None:
        raise UnknownBackend(f"unknown arm backend {key!r} (known: {', '.join(ARM_BACKENDS)})")
    return factory(serial_number, sdk_dir)
