"""Kinova JACO2 drivers: the :class:`Arm` interface, the mock arm, the USB SDK backend."""

from drivers.kinova.arm import Arm, ArmLimits, JACO2_LIMITS
from drivers.kinova.mock import MockArm

__all__ = ["Arm", "ArmLimits", "JACO2_LIMITS", "MockArm"]
