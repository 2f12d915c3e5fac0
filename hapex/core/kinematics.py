"""Kinematics of the JACO2 holding the sensing stick (Pinocchio).

Frames (all transforms are ``T_base_frame``, 4x4 homogeneous, metres):

- ``base``: the arm base, x forward, y left, z up (the frame of the grid and the worlds);
- ``end_effector``: the JACO2 end-effector frame (z out of the hand);
- ``tool_sensor``: the OptoForce sensor, ``tool.sensor_offset_m`` along end-effector z;
- ``tool_tip``: the stick tip, ``tool.stick_length_m`` further along the same z.
  Sensor and tip frames have the end-effector orientation: z along the stick, pointing out.

Joint vector ``q`` (6,): the Kinova API angles in radians (no offsets; degrees only at the SDK
boundary). Joints 1, 4, 5, 6 are continuous: their angles are compared modulo 2 pi. Joints 2 and
3 are revolute with limits.

One :class:`ArmModel` holds one Pinocchio model and data built once from the profile; every
query for the same ``q`` reuses one forward-kinematics pass (FK, frame Jacobian and capsules of a
50 Hz control step cost one pass).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from hapex.config import Profile
from hapex.core.arm_parts import (
    Capsule,
    Part,
    _capsule,
    _CapsuleSpec,
    _norm,
    wrap_pi,
)
from hapex.core.arm_urdf import (
    collision_cylinders,
    continuous_joints,
    pinocchio_xml,
    profile_urdf_xml,
    read_urdf,
)
from hapex.core.ik import IKResult, IKStatus, ik_result, solve_ik
from hapex.core.rotation import rot_y, rot_z
from hapex.core.stick_task import NullSpaceSettings, distance_cost, task_jacobian
from hapex.errors import ConfigError, KinematicsError

__all__ = ["ArmModel", "Capsule", "IKResult", "IKStatus", "Part", "wrap_pi"]

ARM_JOINTS = ("joint_1", "joint_2", "joint_3", "joint_4", "joint_5", "joint_6")
EE_FRAME = "end_effector"
SENSOR_FRAME = "tool_sensor"
TIP_FRAME = "tool_tip"
ARM_LINKS = ("link_1", "link_2", "link_3", "link_4", "link_5", "link_6")
TOOL_LINKS = ("tool_handle", "tool_sensor")
STICK_LINK = "tool_stick"


class ArmModel:
    """The JACO2 + sensing tool kinematic model of one profile. Not thread-safe (one data)."""

    # IK settings: tolerances of the tip pose, and the weight that turns radians of orientation
    # error into metres (an orientation error of 1 rad counts like 0.2 m of position error).
    ik_position_tolerance_m = 1.0e-5
    ik_orientation_tolerance_rad = 1.0e-4
    ik_orientation_weight_m = 0.2
    ik_max_iterations = 300  # error evaluations (FK passes), accepted or not
    ik_max_step_rad = 0.25
    # Keep joints 2 and 3 this far inside their limits.
    limit_margin_rad = 1.0e-3

    def __init__(self, urdf_xml: str, profile: Profile) -> None:
        self.profile = profile
        self.urdf_xml = urdf_xml
        try:
            self._model = pin.buildModelFromXML(pinocchio_xml(urdf_xml))
        except (RuntimeError, ValueError) as e:
            raise ConfigError(f"cannot build the arm model: {e}") from None
        self._data = self._model.createData()
        names = tuple(self._model.names[1:])
        if names != ARM_JOINTS or self._model.nq != 6:
            raise ConfigError(f"arm model must have joints {ARM_JOINTS}, has {names}")
        self.nq = 6
        cont = set(continuous_joints(urdf_xml))
        self.continuous = tuple(n in cont for n in ARM_JOINTS)
        self._cont_mask = np.array(self.continuous)
        lo = np.array(self._model.lowerPositionLimit, dtype=float)
        hi = np.array(self._model.upperPositionLimit, dtype=float)
        self.lower_rad = np.where(self._cont_mask, -np.inf, lo)
        self.upper_rad = np.where(self._cont_mask, np.inf, hi)
        self.velocity_limit_rad_s = np.array(self._model.velocityLimit, dtype=float)
        self._lo_in = np.where(self._cont_mask, -np.inf, lo + self.limit_margin_rad)
        self._hi_in = np.where(self._cont_mask, np.inf, hi - self.limit_margin_rad)
        # The bounds IK keeps the joints in (limits less ``limit_margin_rad``).
        self.inner_lower_rad = self._lo_in.copy()
        self.inner_upper_rad = self._hi_in.copy()

        self._ee_id = self._frame_id(EE_FRAME)
        self._sensor_id = self._frame_id(SENSOR_FRAME)
        self._tip_id = self._frame_id(TIP_FRAME)
        self._capsules = self._capsule_specs()
        # Homogeneous ends (a, b) of every capsule in its link frame: (n, 2, 4).
        self._capsule_ends_link = np.array(
            [[np.append(c.a_link_m, 1.0), np.append(c.b_link_m, 1.0)] for c in self._capsules]
        )
        self._q_cached: np.ndarray | None = None
        self._q_key = b""  # the bytes of _q_cached (the fast equality test)
        self._q_values: list[float] | None = None  # its values (the test of equal values)

        tool = profile.tool
        self._R_explore = (
            rot_z(math.radians(tool.yaw_deg))
            @ rot_y(math.pi / 2.0 + math.radians(tool.pitch_deg))
            @ rot_z(math.radians(tool.roll_deg))
        )
        self._body = (np.array(profile.body.min_m, float), np.array(profile.body.max_m, float))
        self.roll_is_last_joint = self._roll_is_last_joint()

    def _roll_is_last_joint(self) -> bool:
        """True when the stick axis is joint 6's axis and every capsule beyond joint 6 lies on
        it (the tool as built): then turning about the stick is turning joint 6 alone."""
        beyond = {"link_6", *TOOL_LINKS, STICK_LINK}
        for q in (np.zeros(6), np.full(6, 1.0), np.array([0.3, 2.0, 1.0, -0.7, 2.2, 0.4])):
            J = self.tip_jacobian(q)
            z = self.fk_tip(q)[:3, 2]
            if float(np.linalg.norm(J[:3, 5])) > 1e-9 or float(abs(z @ J[3:, 5])) < 1 - 1e-9:
                return False
            tip = self.fk_tip(q)[:3, 3]
            for c in self.collision_capsules(q):
                if c.name not in beyond:
                    continue
                for p in (c.a_m, c.b_m):
                    d = p - tip
                    if float(np.linalg.norm(d - (d @ z) * z)) > 1e-9:
                        return False
        return True

    @classmethod
    def from_profile(cls, profile: Profile) -> ArmModel:
        """Build the model of ``profile``: its URDF with the profile's tool and body."""
        xml = read_urdf(profile.urdf_path)
        return cls(profile_urdf_xml(xml, profile.tool, profile.body), profile)

    # ------------------------------------------------------------------ set-up helpers

    def _frame_id(self, name: str) -> int:
        if not self._model.existFrame(name):
            raise ConfigError(f"arm model has no frame {name!r}")
        return int(self._model.getFrameId(name))

    def _capsule_specs(self) -> tuple[_CapsuleSpec, ...]:
        margin = self.profile.arm.link_margin_m
        specs = []
        for cyl in collision_cylinders(self.urdf_xml):
            if cyl.link in ARM_LINKS:
                part, extra = Part.ARM, margin
            elif cyl.link in TOOL_LINKS:
                part, extra = Part.TOOL, margin
            elif cyl.link == STICK_LINK:
                part, extra = Part.STICK, 0.0
            else:
                continue  # the fixed base link and the body are not moving parts
            a, b = cyl.endpoints_link_m()
            specs.append(
                _CapsuleSpec(cyl.link, part, self._frame_id(cyl.link), a, b, cyl.radius_m + extra)
            )
        if not any(s.part is Part.STICK for s in specs):
            raise ConfigError("arm model has no stick collision cylinder")
        return tuple(specs)

    # ------------------------------------------------------------------ forward kinematics

    def _check_q(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (6,):
            raise KinematicsError(f"expected 6 joint angles, got shape {q.shape}")
        return q

    def _update(self, q: np.ndarray) -> None:
        """One kinematics pass for ``q`` (joint placements, joint Jacobians, frame placements),
        cached until ``q`` changes: FK, Jacobian and capsules of one ``q`` share it, in any
        order. The joint Jacobians cost well under a microsecond more than plain FK."""
        key = q.tobytes()
        if key == self._q_key:
            return
        values = q.tolist()
        if values == self._q_values:  # equal values (0.0 and -0.0; as numpy's ==, nan unequal)
            return
        pin.computeJointJacobians(self._model, self._data, q)
        pin.updateFramePlacements(self._model, self._data)
        self._q_cached = q.copy()
        self._q_key = key
        self._q_values = values

    def _pose(self, frame_id: int, q: np.ndarray) -> np.ndarray:
        q = self._check_q(q)
        self._update(q)
        return np.array(self._data.oMf[frame_id].homogeneous)

    def fk_ee(self, q: np.ndarray) -> np.ndarray:
        """``T_base_end_effector`` (4x4) at joint angles ``q`` (rad)."""
        return self._pose(self._ee_id, q)

    def fk_sensor(self, q: np.ndarray) -> np.ndarray:
        """``T_base_tool_sensor`` (4x4)."""
        return self._pose(self._sensor_id, q)

    def fk_tip(self, q: np.ndarray) -> np.ndarray:
        """``T_base_tool_tip`` (4x4): the stick tip, z along the stick pointing out."""
        return self._pose(self._tip_id, q)

    def tip_and_sensor_m(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The tip's and the sensor's positions (base frame): ``fk_tip(q)[:3, 3]`` and
        ``fk_sensor(q)[:3, 3]``, the same numbers, without the 4x4 poses."""
        q = self._check_q(q)
        self._update(q)
        oMf = self._data.oMf
        return np.array(oMf[self._tip_id].translation), np.array(oMf[self._sensor_id].translation)

    def joint_origins_m(self, q: np.ndarray) -> np.ndarray:
        """The origins of joints 1-6 at ``q`` (base frame, one row each, metres)."""
        q = self._check_q(q)
        self._update(q)
        return np.array([self._data.oMi[j].translation for j in range(1, 7)])

    def tip_jacobian(self, q: np.ndarray) -> np.ndarray:
        """6x6 Jacobian of the tip: rows (vx, vy, vz, wx, wy, wz) of the tip point, expressed
        in base-frame axes (Pinocchio LOCAL_WORLD_ALIGNED); m/rad and rad/rad."""
        q = self._check_q(q)
        self._update(q)
        return np.array(
            pin.getFrameJacobian(
                self._model, self._data, self._tip_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
            )
        )

    def collision_capsules(self, q: np.ndarray) -> list[Capsule]:
        """Capsules (base frame) enclosing links 1-6 (hand included) and the tool handle and
        sensor, each with the profile's ``link_margin_m``, and the stick (its own radius, no
        margin: the stick is what touches). The fixed base link is left out (it never moves;
        the body box stands for everything below it)."""
        q = self._check_q(q)
        self._update(q)
        oMf = self._data.oMf
        H = np.array([oMf[s.frame_id].homogeneous for s in self._capsules])  # (n, 4, 4)
        ends = np.einsum("nij,nkj->nki", H, self._capsule_ends_link)  # (n, 2, 4)
        a_m, b_m = ends[:, 0, :3], ends[:, 1, :3]
        return [
            _capsule(s.name, s.part, a, b, s.radius_m)
            for s, a, b in zip(self._capsules, a_m, b_m)  # (rows: a_m[i], b_m[i])
        ]

    def body_exempt_capsules(self) -> tuple[str, ...]:
        """Capsules that may be skipped against the body box: link_1 only turns about the
        vertical axis on top of the base, above the body, so it can never reach the body."""
        return ("link_1",)

    def body_box(self) -> tuple[np.ndarray, np.ndarray]:
        """``(min_m, max_m)`` of the robot body box in the base frame."""
        return self._body[0].copy(), self._body[1].copy()

    # ------------------------------------------------------------------ joint space

    def joint_delta(self, q_from: np.ndarray, q_to: np.ndarray) -> np.ndarray:
        """``q_to - q_from`` per joint, continuous joints by the shortest way (within pi)."""
        d = np.asarray(q_to, float) - np.asarray(q_from, float)
        return np.where(self._cont_mask, wrap_pi(d), d)

    def within_limits(self, q: np.ndarray) -> bool:
        q = np.asarray(q, float)
        return bool(np.all(q >= self.lower_rad) and np.all(q <= self.upper_rad))

    # ------------------------------------------------------------------ inverse kinematics

    def exploring_rotation(self) -> np.ndarray:
        """``R_base_tip`` at the profile's fixed tool orientation.

        ``R = Rz(yaw) Ry(90 deg + pitch) Rz(roll)`` (angles from ``[tool]``): at zero angles the
        stick (tip z) points along base +x and tip x points down (base -z); positive
        ``pitch_deg`` tips the stick down, positive ``yaw_deg`` turns it left (towards +y),
        ``roll_deg`` turns the tool about the stick.
        """
        return self._R_explore.copy()

    def task_jacobian(self, q: np.ndarray) -> np.ndarray:
        """5x6 Jacobian of the stick task (tip velocity, and the angular velocity across the
        stick in the tip's x and y axes): :func:`hapex.core.stick_task.task_jacobian`."""
        return task_jacobian(self.tip_jacobian(q), self.fk_tip(q)[:3, :3])

    def ik_tip(
        self,
        p_base_m: np.ndarray,
        q_seed: np.ndarray,
        rotation: np.ndarray | None = None,
        free_roll: bool = True,
        null_space: NullSpaceSettings | None = None,
    ) -> IKResult:
        """Joint angles that put the stick tip at ``p_base_m`` with the stick axis of
        ``rotation`` (default: :meth:`exploring_rotation`), starting from ``q_seed``.

        ``free_roll`` (default): the five-dimensional stick task; the roll about the stick is
        spent on joint-limit, singularity and body distance and, when those are comfortable,
        held at ``rotation``'s roll (:mod:`hapex.core.stick_task`). ``free_roll=False``: the
        full pose ``rotation`` (calibration poses, where the sensor's roll matters).
        Levenberg-Marquardt, deterministic (:mod:`hapex.core.ik`).
        """
        R_target = self._R_explore if rotation is None else np.asarray(rotation, dtype=float)
        seed = self._check_q(q_seed)
        full = self._ik_full(p_base_m, seed, R_target)
        if not free_roll or self.roll_is_last_joint:
            # With the stick and every part beyond joint 6 on joint 6's axis, the roll is joint
            # 6 alone (continuous): it changes no joint limit, singularity or clearance, so the
            # full pose at the preferred roll is the stick task's solution exactly.
            return full
        # The full pose at the preferred roll is the stick task's optimum when every distance
        # is comfortable there (H = 0); otherwise solve the stick task and spend the roll.
        settings = null_space or NullSpaceSettings()
        if full.converged and distance_cost(self, full.q, settings) == 0.0:
            return full
        return solve_ik(self, p_base_m, seed, R_target, True, settings)

    def _tip_error(self, q: np.ndarray, p_target: np.ndarray, R_target: np.ndarray) -> np.ndarray:
        """The weighted 6D error that moves the tip onto the target, world-frame vectors:
        ``[p_target - p, w log(R_target R^T)]`` (m, and rad scaled by ``w`` metres)."""
        self._update(q)
        M = self._data.oMf[self._tip_id]
        e = np.empty(6)
        e[:3] = p_target - M.translation
        e[3:] = self.ik_orientation_weight_m * pin.log3(R_target @ M.rotation.T)
        return e

    def _ik_full(self, p_base_m: np.ndarray, q_seed: np.ndarray, R_target: np.ndarray) -> IKResult:
        """The full-pose Levenberg-Marquardt of :mod:`hapex.core.ik` on the Pinocchio data
        directly (the fast path: most stick-task solutions are the full pose at the preferred
        roll)."""
        p_target = np.asarray(p_base_m, dtype=float).reshape(3)
        seed = self._check_q(q_seed)
        q = np.clip(seed.copy(), self._lo_in, self._hi_in)
        w = self.ik_orientation_weight_m
        tol_p, tol_r = self.ik_position_tolerance_m, self.ik_orientation_tolerance_rad
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        eye = np.eye(6)
        weights = np.array([1.0, 1.0, 1.0, w, w, w])
        e = self._tip_error(q, p_target, R_target)
        cost = float(e @ e)
        mu = 1.0
        evaluations = 1
        while evaluations < self.ik_max_iterations:
            if _norm(e[:3]) < tol_p and _norm(e[3:]) < w * tol_r:
                break
            J = pin.getFrameJacobian(self._model, self._data, self._tip_id, lwa) * weights[:, None]
            A, g = J.T @ J, J.T @ e
            improved = False
            while evaluations < self.ik_max_iterations and mu < 1e12:
                dq = np.linalg.solve(A + (mu * 0.5 * cost + 1e-12) * eye, g)
                step = float(abs(dq).max())  # np.max(np.abs(dq)): the same reduction
                if step > self.ik_max_step_rad:
                    dq *= self.ik_max_step_rad / step
                q_new = np.clip(q + dq, self._lo_in, self._hi_in)
                e_new = self._tip_error(q_new, p_target, R_target)
                evaluations += 1
                cost_new = float(e_new @ e_new)
                if cost_new < cost:
                    q, e, cost = q_new, e_new, cost_new
                    mu = max(mu / 3.0, 1e-3)
                    improved = True
                    break
                mu *= 4.0
            if not improved:
                break  # a local minimum of the error: out of reach (or at a joint limit)
        ep = _norm(e[:3])
        er = _norm(e[3:]) / w
        converged = ep < tol_p and er < tol_r
        return ik_result(
            q, seed, self._cont_mask, self._lo_in, self._hi_in, converged, ep, er, evaluations
        )
