"""Kinova JACO2 drivers: the :class:`Arm` interface, the mock arm, the USB SDK backend."""

from drivers.kinova.arm import JACO2_LIMITS, Arm, ArmLimits
from drivers.kinova.mock import MockArm

__all__ = ["Arm", "ArmLimits", "JACO2_LIMITS", "MockArm"]
