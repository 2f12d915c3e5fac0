import ctypes

import pytest

from drivers.kinova import sdk_types as t


@pytest.mark.parametrize(
    ("struct", "size"),
    [
        (t.AngularInfo, 28),
        (t.CartesianInfo, 24),
        (t.FingersPosition, 12),
        (t.AngularPosition, 40),
        (t.CartesianPosition, 36),
        (t.UserPosition, 76),
        (t.Limitation, 36),
        (t.TrajectoryPoint, 120),
        (t.KinovaDevice, 60),
    ],
)
def test_struct_sizes_match_the_sdk(struct, size):
    assert ctypes.sizeof(struct) == size


@pytest.mark.parametrize(
    ("struct", "field", "offset"),
    [
        (t.UserPosition, "Type", 0),
        (t.UserPosition, "Delay", 4),
        (t.UserPosition, "CartesianPosition", 8),
        (t.UserPosition, "Actuators", 32),
        (t.UserPosition, "HandMode", 60),
        (t.UserPosition, "Fingers", 64),
        (t.TrajectoryPoint, "Position", 0),
        (t.TrajectoryPoint, "LimitationsActive", 76),
        (t.TrajectoryPoint, "SynchroType", 80),
        (t.TrajectoryPoint, "Limitations", 84),
        (t.AngularPosition, "Fingers", 28),
        (t.CartesianPosition, "Fingers", 24),
        (t.KinovaDevice, "Model", 20),
        (t.KinovaDevice, "VersionMajor", 40),
        (t.KinovaDevice, "DeviceType", 52),
        (t.KinovaDevice, "DeviceID", 56),
        (t.Limitation, "accelerationParameter3", 32),
    ],
)
def test_field_offsets_match_the_sdk(struct, field, offset):
    assert getattr(struct, field).offset == offset


def test_zero_filled_trajectory_point_is_all_zero_bytes():
    assert bytes(t.TrajectoryPoint()) == bytes(120)


def test_enum_values():
    assert t.PositionType.ANGULAR_VELOCITY == 8
    assert t.PositionType.CARTESIAN_VELOCITY == 7
    assert t.PositionType.ANGULAR_POSITION == 2
    assert t.PositionType.CARTESIAN_POSITION == 1
    assert (t.HandMode.HAND_NOMOVEMENT, t.HandMode.POSITION_MODE, t.HandMode.VELOCITY_MODE) == (
        0,
        1,
        2,
    )


@pytest.mark.parametrize(
    ("code", "text"),
    [
        (1, "1 (success)"),
        (1015, "1015 (no device found)"),
        (2002, "2002 (comm library not loaded)"),
        (2101, "2101 (API not initialised)"),
        (4242, "4242 (unknown SDK error 4242)"),
    ],
)
def test_result_codes_have_messages(code, text):
    assert t.describe_result(code) == text
