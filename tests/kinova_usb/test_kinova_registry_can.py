"""Backends by name, and the Kinova CAN refusal."""

import pytest

from drivers.errors import DeviceNotFound, NotSupported
from drivers.kinova.arm import Arm
from drivers.kinova.can import KinovaCanArm
from drivers.kinova.registry import ARM_BACKENDS, UnknownBackend, create_arm
from drivers.kinova.usb import KinovaUsbArm, UsbArmState

CAN_MESSAGE = (
    "Kinova publishes no CAN protocol for Gen2 arms; a CAN backend cannot be "
    "written from public facts"
)


def test_kinova_can_refuses_with_the_reason():
    with pytest.raises(NotSupported) as e:
        KinovaCanArm()
    assert str(e.value).startswith(CAN_MESSAGE)


def test_registry_kinova_can_refuses():
    with pytest.raises(NotSupported, match="no CAN protocol for Gen2"):
        create_arm("kinova-can")


def test_registry_builds_the_usb_backend_without_touching_the_sdk(tmp_path):
    # Construction is lazy: nothing is loaded until connect(), so a missing SDK fails there.
    arm = create_arm("kinova-usb", serial_number="PJ1", sdk_dir=tmp_path)
    assert isinstance(arm, KinovaUsbArm)
    assert arm.serial_number == "PJ1"
    assert arm.state is UsbArmState.DISCONNECTED
    with pytest.raises(DeviceNotFound, match="Kinova SDK not found"):
        arm.connect()


def test_registry_builds_the_mock():
    arm = create_arm("mock")
    assert isinstance(arm, Arm)
    assert type(arm).__name__ == "MockArm"


def test_registry_accepts_enum_members_with_a_value():
    class Named:
        value = "kinova-usb"

    assert isinstance(create_arm(Named()), KinovaUsbArm)  # type: ignore[arg-type]


def test_unknown_backend_lists_the_known_names():
    with pytest.raises(UnknownBackend) as e:
        create_arm("kinova-ethernet")
    assert all(name in str(e.value) for name in ARM_BACKENDS)
