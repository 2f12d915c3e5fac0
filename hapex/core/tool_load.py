"""The tool's weight as joint torques, and the joint deflection (tip sag) they cause.

The tool hangs on the end effector: the handle and the OptoForce dome, taken together at the
sensor, and the stick at its middle. Its weight, carried through the tip Jacobian to those
points, gives the joint torques ``tau = J_c^T m g``. A compliant joint bends by
``compliance * tau``, so the link sags the way gravity pulls; the encoders (before the
compliant torque sensors) do not see it. The simulated rig's mock arm sags so
(``drivers.kinova.dynamics``); hapex adds the same deflection to the joints it reads when the
profile states the arm's compliance (``[motion] joint_compliance_rad_per_nm``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from hapex.config import Profile
from hapex.core.kinematics import ArmModel

GRAVITY_MPS2 = 9.81

# The handle and dome the gripper holds: not in the profile (which gives the stick's mass only);
# an aluminium handle of this size and the 20 N dome weigh about this much together.
HANDLE_AND_SENSOR_KG = 0.20


def _skew(r: np.ndarray) -> np.ndarray:
    x, y, z = r.tolist()
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def tool_load_torque(
    profile: Profile, model: ArmModel
) -> Callable[[Sequence[float]], Sequence[float]]:
    """``q -> joint torques (Nm)`` of the tool's weight at link angles ``q``."""
    loads = (
        (HANDLE_AND_SENSOR_KG, 0.0),  # at the sensor
        (profile.tool.stick_mass_kg, 0.5),  # the stick's middle
    )

    # The weights as forces (N, base frame), made once.
    weights = [(np.array([0.0, 0.0, -mass * GRAVITY_MPS2]), along) for mass, along in loads]

    def torque(q: Sequence[float]) -> Sequence[float]:
        qa = np.asarray(q, dtype=float)
        J = model.tip_jacobian(qa)
        tip, sensor = model.tip_and_sensor_m(qa)  # fk_tip(qa)[:3, 3], fk_sensor(qa)[:3, 3]
        Jv, Jw = J[:3], J[3:]
        tau = np.zeros(6)
        for force, along in weights:
            c = sensor + along * (tip - sensor)
            Jc = Jv - _skew(c - tip) @ Jw  # v_c = v_tip + w x (c - tip)
            tau += Jc.T @ force
        return tuple(tau.tolist())

    return torque


def joint_deflection(
    profile: Profile, model: ArmModel
) -> Callable[[np.ndarray], np.ndarray] | None:
    """``q_encoder -> link - encoder`` (rad) from the profile's joint compliance, or None."""
    c = np.asarray(profile.motion.joint_compliance_rad_per_nm, dtype=float)
    if not np.any(c):
        return None
    torque = tool_load_torque(profile, model)

    def deflection(q: np.ndarray) -> np.ndarray:
        return np.asarray(c * np.asarray(torque(tuple(float(v) for v in q))))

    return deflection
