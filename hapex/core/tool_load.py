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
from hapex.core.exact_float import fma_split, split
from hapex.core.kinematics import ArmModel

GRAVITY_MPS2 = 9.81

# The handle and dome the gripper holds: not in the profile (which gives the stick's mass only);
# an aluminium handle of this size and the 20 N dome weigh about this much together.
HANDLE_AND_SENSOR_KG = 0.20


def tool_load_torque(
    profile: Profile, model: ArmModel
) -> Callable[[Sequence[float]], Sequence[float]]:
    """``q -> joint torques (Nm)`` of the tool's weight at link angles ``q``."""
    loads = (
        (HANDLE_AND_SENSOR_KG, 0.0),  # at the sensor
        (profile.tool.stick_mass_kg, 0.5),  # the stick's middle
    )

    # The weights (N, along -z of the base frame), made once.
    weights = [(-mass * GRAVITY_MPS2, along) for mass, along in loads]

    def torque(q: Sequence[float]) -> Sequence[float]:
        # tau = sum over loads of Jc^T (0, 0, -m g), Jc = Jv - skew(c - tip) @ Jw: only Jc's z
        # row counts, Jv[2] - (-(c - tip)_y * Jw[0] + (c - tip)_x * Jw[1]), in plain floats
        # by the same operations numpy's matrix products do on this machine (OpenBLAS's
        # kernel: the second product fused, fma; the zero terms exact): the same numbers as
        # the 3x3 / 3x6 / 6x3 products (checked on 50,000 random configurations), without
        # their per-call cost.
        qa = np.asarray(q, dtype=float)
        J = model.tip_jacobian(qa)
        tip, sensor = model.tip_and_sensor_m(qa)
        jv2, jw0, jw1 = J[2].tolist(), J[3].tolist(), J[4].tolist()
        tx, ty, _tz = tip.tolist()
        sx, sy, _sz = sensor.tolist()
        tau = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        for w, along in weights:
            x = (sx + along * (tx - sx)) - tx  # (c - tip), c = sensor + along (tip - sensor)
            ny = -((sy + along * (ty - sy)) - ty)
            xs = split(x)
            for i in range(6):
                b = jw1[i]
                tau[i] = tau[i] + (jv2[i] - fma_split(x, xs, b, ny * jw0[i])) * w
        return tuple(tau)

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
