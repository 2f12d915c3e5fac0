"""The motion executor: the arm, pacer, clock, scene and latch a move runs on, the measured
state (joint observer, tip) and the per-step safety checks (collision ahead, joint limits).

The loops themselves live beside it: :mod:`hapex.runtime.motion.line` (straight lines of the
tip) and :mod:`hapex.runtime.motion.joints` (joint-space moves); stopping in
:mod:`hapex.runtime.motion.stops`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from drivers.kinova.arm import Arm
from drivers.kinova.pacer import Pacer
from hapex.core.boundary import Boundary
from hapex.core.collision import CollisionScene
from hapex.core.compensation import ReachableLimits, VelocityRatioObserver
from hapex.core.control import ControllerConfig, KinematicModel
from hapex.core.grid import Index
from hapex.core.joint_estimate import JointEstimator
from hapex.core.kinematics import ArmModel
from hapex.runtime.clock import Clock
from hapex.runtime.contact import ContactMonitor
from hapex.runtime.motion import stops
from hapex.runtime.motion.late import LateSteps
from hapex.runtime.motion.moving import moving
from hapex.runtime.motion.near_zones import NearSpace
from hapex.runtime.motion.outcome import (
    FINE_SETTLE_KINDS,
    ExtendFn,
    MoveKind,
    MoveOutcome,
    PassedFn,
    TrajectoryPoint,
)
from hapex.runtime.motion.step_checks import StepChecks
from hapex.runtime.motion.timing import StepTiming
from hapex.runtime.snapshot import ArmSnapshot
from hapex.runtime.stop import StopLatch


class MotionExecutor:
    """Runs straight-line moves of the stick tip on a rig's arm, pacer, clock and scene."""

    def __init__(
        self,
        model: ArmModel,
        arm: Arm,
        pacer: Pacer,
        clock: Clock,
        latch: StopLatch,
        monitor: ContactMonitor,
        scene: CollisionScene | None,
        controller: ControllerConfig,
        rotation_ref: np.ndarray,
        period_s: float = 0.02,
        goal_tolerance_m: float = 0.002,
        fine_tolerance_m: float = 0.0005,
        settle_s: float = 0.06,
        accel_mps2: float = 0.5,
        jerk_mps3: float = 4.0,
    ) -> None:
        self.model = model
        self.arm = arm
        self.pacer = pacer
        self.clock = clock
        self.latch = latch
        self.monitor = monitor
        self.scene = scene
        self.controller = controller
        self.rotation_ref = rotation_ref
        self.period_s = period_s
        self.goal_tolerance_m = goal_tolerance_m
        self.fine_tolerance_m = fine_tolerance_m
        self.settle_s = settle_s
        # Moves that settle on their target (to ``fine_tolerance_m``, for up to ``settle_s``)
        # once the reference is at rest; the others end there when the tip is within
        # ``end_tolerance_m`` (else they settle as well).
        self.fine_settle_kinds: frozenset[MoveKind] = FINE_SETTLE_KINDS
        self.end_tolerance_m = 0.001  # about one encoder count at the tip
        # Half a firmware cycle of measurement age; the command acts from the next cycle for
        # two cycles, so its centre lies 1.5 cycles ahead.
        self.measure_delay_s = 0.5 * arm.limits.cycle_period_s
        self.command_lead_s = 1.5 * arm.limits.cycle_period_s
        self._last_qd = np.zeros(6)
        self._last_q: np.ndarray | None = None
        self.accel_mps2 = accel_mps2
        self.jerk_mps3 = jerk_mps3
        self.trajectory: list[TrajectoryPoint] = []
        self.record_trajectory = True
        self.timing = StepTiming()  # every step's lateness and compute, whole run
        self.step_compute_s: list[float] = self.timing.compute_s
        self.step_times_s: list[float] = []
        self.step_wake_s: list[float] = []  # when each step actually started (clock time)
        self.tool_path_m = 0.0
        # The straight lines the tip was moved along: each line move from where it started to
        # where it came to rest (the grid path of the explore summary; turns are not lines).
        self.line_path_m = 0.0
        self.moves_run = 0  # straight-line moves; each ends with the arm at rest
        self._last_tip: np.ndarray | None = None
        self.settle_timeout_s = 3.0
        self.observer_gain = 0.3
        # The share of the firmware's joint acceleration limit a line's reference may ask of
        # any joint (path_accel_mps2); the rest is for the position correction, each joint's
        # lead for its lag, and the Jacobian's change along the line at speed, which
        # path_accel_mps2 does not count: on a transit folding the arm towards the wrist
        # singularity at 0.2 m/s, 0.65 doubled the tracking error (0.9 -> 1.75 mm; 7.2 mm in
        # a 10x10x6 run) and 0.8 stopped it at 10 mm (BENCHMARKS 4a). Kept at 0.5.
        self.joint_accel_share = 0.5
        self.path_accel_samples = 4  # steps of the walk along a line in path_accel_mps2
        self._counts_rad = np.asarray(arm.limits.encoder_resolution_rad, dtype=float)
        # The second level of the dead-man: a step starting this late brakes the arm and the
        # move is re-planned; repeated lateness stops the run (motion/late.py).
        self.late = LateSteps(1.5 * period_s)
        # Ground truth (simulated rig only): the true tip position, for benchmarks.
        self.truth_tip: Callable[[], np.ndarray] | None = None
        self.true_errors_m: list[float] = []
        # Speed profile of probes (hapex.runtime.motion.speed_profile): the travel a contact
        # stop may take from the first sample over threshold, the time the arm keeps its speed
        # after it, whether contact stops brake every joint in proportion, and how far before
        # the stick's entry into the unknown cell the probe speed applies.
        self.stop_budget_m = 0.0045
        self.stop_delay_s = 0.012
        self.contact_brake_proportional = False
        self.boundary_margin_m = 0.003
        self.checks = StepChecks(self)
        # Published for screens and other threads (never read the arm or model from there).
        self.snapshot: ArmSnapshot | None = None
        # Learns what part of a commanded joint velocity the arm reaches, and sends what reaches
        # the wanted one (hapex.core.compensation); None: commands go out as computed.
        self.velocity_observer: VelocityRatioObserver | None = None
        # The links' deflection under the tool's weight from the encoder angles (the encoders
        # do not see it; hapex.core.tool_load); None: stiff joints.
        self.deflection: Callable[[np.ndarray], np.ndarray] | None = None
        self._last_sent = np.zeros(6)  # the last point handed to the pacer
        # The actuators' velocity lag (the slowest joint's equivalent delay), as far as the
        # profile knows it.
        self.arm_lag_s = 0.0
        # The joints' estimate on the loop's actuator model (hapex.core.joint_estimate), and
        # each joint's command lead for its lag; None: predict with the velocity sent, no lead
        # (an ideal arm). Set by hapex.runtime.motion.identified.
        self.joint_estimator: JointEstimator | None = None
        self.joint_lead_s: np.ndarray | None = None
        self._last_wanted = np.zeros(6)

    @property
    def watchdog_s(self) -> float:
        return self.late.watchdog_s

    @watchdog_s.setter
    def watchdog_s(self, value: float) -> None:
        self.late.watchdog_s = value

    @property
    def late_stops(self) -> int:
        return self.late.count

    # -- measurement ------------------------------------------------------------------------
    def measured_q(self) -> np.ndarray:
        q = np.asarray(self.arm.read_joint_positions_rad(), dtype=float)
        if self.deflection is not None:
            q = q + self.deflection(q)
        self._last_q = q
        return q

    def tip_m(self, q: np.ndarray | None = None) -> np.ndarray:
        q = self.measured_q() if q is None else q
        return np.asarray(self.model.fk_tip(q)[:3, 3], dtype=float)  # type: ignore[attr-defined]

    def publish(self, q: np.ndarray | None = None) -> ArmSnapshot:
        """Measure (on the loop's thread) and publish the arm's snapshot; the loop also
        publishes one every control step (:meth:`_track`)."""
        q = self.measured_q() if q is None else q
        tip = self.tip_m(q)
        self.snapshot = ArmSnapshot(
            self.clock.now_s(), tuple(float(v) for v in q), (tip[0], tip[1], tip[2])
        )
        return self.snapshot

    def _track(self, t_s: float, q: np.ndarray, tip: np.ndarray, ref: np.ndarray) -> None:
        self.snapshot = ArmSnapshot(
            t_s, tuple(float(v) for v in q), (float(tip[0]), float(tip[1]), float(tip[2]))
        )
        if self._last_tip is not None:
            self.tool_path_m += float(np.linalg.norm(tip - self._last_tip))
        self._last_tip = tip
        if self.record_trajectory:
            self.trajectory.append(
                TrajectoryPoint(
                    t_s,
                    tuple(float(v) for v in q),
                    tuple(float(v) for v in tip),  # type: ignore[arg-type]
                    tuple(float(v) for v in ref),  # type: ignore[arg-type]
                )
            )

    def _observe(
        self, q_meas: np.ndarray, q_prev: np.ndarray | None, qd_sent: np.ndarray
    ) -> np.ndarray:
        """Joint estimate between encoder counts: predict with the velocity sent over the last
        period, correct towards the (coarsely quantised) measurement. A prediction more than a
        few counts off the measurement is dropped for the measurement (the arm did not do what
        was sent). With a joint estimator (an arm with a known lag), its actuator model
        predicts instead and the estimate is of the joints now."""
        est = self.joint_estimator
        if est is not None:
            if q_prev is None:
                est.restart(q_meas)
                return q_meas
            return est.estimate(q_meas)
        if q_prev is None or self.observer_gain >= 1.0:
            return q_meas
        q_pred = q_prev + qd_sent * self.period_s
        err = q_meas - q_pred
        if float(np.max(np.abs(err) / self._counts_rad)) > 4.0:
            return q_meas
        return q_pred + self.observer_gain * err

    def path_accel_mps2(self, q: np.ndarray, direction: np.ndarray) -> float:
        """The path acceleration limit for a line from ``q`` along ``direction``: the profile's
        Cartesian limit, lowered so that no joint needs more than ``joint_accel_share`` of the
        firmware's acceleration limit (which would truncate the command), counting what the
        velocity observer adds to the command."""
        n = float(np.linalg.norm(direction))
        if n < 1e-9:
            return self.accel_mps2
        twist = np.zeros(6)
        twist[:3] = direction / n
        # The joints' share of a path acceleration grows along a line that heads towards a
        # stretched arm: take the worst over the line (walked in a few first-order steps from
        # ``q`` with ``direction`` its length), not only where it starts.
        qdd_per_mps2 = np.zeros(6)
        q_at = np.asarray(q, dtype=float)
        for i in range(self.path_accel_samples + 1):
            J = self.model.tip_jacobian(q_at)  # type: ignore[attr-defined]
            qd_per_mps = np.linalg.lstsq(J, twist, rcond=None)[0]
            qdd_per_mps2 = np.maximum(qdd_per_mps2, np.abs(qd_per_mps))
            if i < self.path_accel_samples:
                q_at = q_at + qd_per_mps * (n / self.path_accel_samples)
        if self.velocity_observer is not None:
            # The firmware truncates the setpoint sent, which carries the observer's gain.
            qdd_per_mps2 = qdd_per_mps2 * self.velocity_observer.gain()
        limit = np.asarray(self.arm.limits.accel_rad_s2) * self.joint_accel_share
        worst = float(np.max(qdd_per_mps2 / limit))
        return self.accel_mps2 if worst <= 0 else min(self.accel_mps2, 1.0 / worst)

    def led(self, qd_rad_s: np.ndarray, gain: np.ndarray) -> np.ndarray:
        """The wanted joint velocity led by each joint's lag (``qd + lead * dqd/dt``: the
        velocity of ``lead`` later, to first order), so that the lagging joint reaches it when
        wanted; never past a joint's speed limit once ``gain`` is applied (the lead is what
        gives way). The wanted velocity as it is without a lead."""
        qd = np.asarray(qd_rad_s, dtype=float)
        if self.joint_lead_s is None:
            return qd
        out = qd + self.joint_lead_s * (qd - self._last_wanted) / self.period_s
        self._last_wanted = qd.copy()
        cap = np.maximum(np.asarray(self.arm.limits.speed_rad_s) / gain, np.abs(qd))
        return np.asarray(np.clip(out, -cap, cap))

    def sent_points(self, first: np.ndarray, then: np.ndarray) -> None:
        """The step's two points as handed to the pacer: the joint estimate's model runs on
        them."""
        est = self.joint_estimator
        if est is None:
            return
        obs = self.velocity_observer
        est.commanded(first, then, np.ones(6) if obs is None else obs.ratio)

    # -- safety checks --------------------------------------------------------------------------
    def predict_collision(self, q_next: np.ndarray, open_cells: frozenset[Index]) -> str | None:
        if self.scene is None:
            return None
        caps = self.model.collision_capsules(q_next)  # type: ignore[attr-defined]
        report = self.scene.check_open(caps, open_cells)
        return report.describe() if report.collides else None

    def stop_horizon_s(self, qd_rad_s: np.ndarray) -> float:
        """See :func:`hapex.runtime.motion.stops.stop_horizon_s`; on an arm that falls short
        of its commands (velocity observer), the boosted setpoint takes ``1 / ratio`` longer
        to ramp down, and the actuators' lag (``arm_lag_s``) adds its delay."""
        obs = self.velocity_observer
        if obs is None:
            return stops.stop_horizon_s(self.arm.limits, self.period_s, qd_rad_s) + self.arm_lag_s
        ratio = np.minimum(obs.ratio, 1.0)
        return (
            stops.stop_horizon_s(self.arm.limits, self.period_s, np.asarray(qd_rad_s) / ratio)
            + self.arm_lag_s
        )

    def braking_accel_rad_s2(self) -> np.ndarray:
        """Each joint's deceleration as the tip sees it in a stop: the firmware's limit on the
        setpoint, times the part of it the joint reaches (a boosted setpoint takes
        ``1 / ratio`` longer to ramp down: the joint brakes at ``ratio`` times the limit)."""
        a = np.asarray(self.arm.limits.accel_rad_s2, dtype=float)
        obs = self.velocity_observer
        return a if obs is None else a * np.minimum(obs.ratio, 1.0)

    def _ramp_within_limits(self, qd_rad_s: np.ndarray, delta_rad_s: np.ndarray) -> float:
        return stops.ramp_within_limits(self.arm.limits, qd_rad_s, delta_rad_s)

    def within_firmware_accel(
        self, first: np.ndarray, then: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The step's two points, their changes shortened in proportion (all joints by one
        factor, so the path keeps its direction) where a joint would change faster than the
        firmware's acceleration limit allows in a cycle (the firmware would truncate that joint
        alone). Only with a velocity observer, whose gain can ask for more than the reference's
        acceleration limit planned for; otherwise the points are returned as they are."""
        last = self._last_sent
        self._last_sent = then
        if self.velocity_observer is None:
            return first, then
        dv = np.asarray(self.arm.limits.accel_rad_s2) * self.arm.limits.cycle_period_s
        step1, step2 = first - last, then - first
        need = float(np.max(np.maximum(np.abs(step1), np.abs(step2)) / dv))
        if need <= 1.0:
            return first, then
        first = last + step1 / need
        then = first + step2 / need
        self._last_sent = then
        return first, then

    @property
    def control_model(self) -> KinematicModel:
        """The model the controller step runs on: the arm model, with the speed limits a
        boosted command leaves when there is a velocity observer."""
        if self.velocity_observer is None:
            return self.model
        return ReachableLimits(self.model, self.velocity_observer)  # type: ignore[return-value]

    def command_gain(self, qd_rad_s: np.ndarray) -> tuple[np.ndarray, float]:
        """Per-joint factor on this step's velocity from the velocity observer (ones without
        one), and the common slow-down in (0, 1] that keeps the sent velocity within the joint
        speed limits (the arm then moves that much slower than asked: the reference must
        wait); records what is sent."""
        obs = self.velocity_observer
        if obs is None:
            return np.ones(6), 1.0
        gain = obs.gain()
        over = float(np.max(np.abs(qd_rad_s) * gain / np.asarray(self.arm.limits.speed_rad_s)))
        slow = 1.0 if over <= 1.0 else 1.0 / over
        obs.sent(qd_rad_s * gain * slow)
        return gain, slow

    def joint_limit_violation(self, q_next: np.ndarray) -> str | None:
        lo = self.model.lower_rad  # type: ignore[attr-defined]
        hi = self.model.upper_rad  # type: ignore[attr-defined]
        bad = np.nonzero((q_next < lo) | (q_next > hi))[0]
        if bad.size:
            j = int(bad[0])
            return f"joint {j + 1} would leave its limits ({np.degrees(q_next[j]):.1f} deg)"
        return None

    # -- moves ------------------------------------------------------------------------------
    async def move_line(
        self,
        target_m: np.ndarray,
        speed_mps: float,
        kind: MoveKind,
        open_cells: frozenset[Index] = frozenset(),
        extend: ExtendFn | None = None,
        on_passed: PassedFn | None = None,
        lookahead_m: float = 0.03,
        rotation_ref: np.ndarray | None = None,
        boundary: Boundary | None = None,
        near: NearSpace | None = None,
    ) -> MoveOutcome:
        """Drive the tip in a straight line to ``target_m`` and return with the arm at rest
        (:func:`hapex.runtime.motion.line.move_line`). With a ``boundary`` (the unknown cell
        a probe heads into) the move runs at ``speed_mps`` in known-free space and at the
        boundary's speed from just before the stick enters the cell."""
        from hapex.runtime.motion.line import move_line

        with moving(self.clock):
            out = await move_line(
                self,
                target_m,
                speed_mps,
                kind,
                open_cells,
                extend=extend,
                on_passed=on_passed,
                lookahead_m=lookahead_m,
                rotation_ref=rotation_ref,
                boundary=boundary,
                near=near,
            )
        self.line_path_m += out.path_length_m
        return out

    async def fresh_sample(self) -> None:
        """Before a move starts: when the event loop was busy at rest (planning the next move
        takes tens of milliseconds) the sensor task could not run, so the newest sample is
        old. Yield until the overdue samples are in (at most the stale limit; the first step's
        sample-age check then decides), so that an idle sensor is not taken for a dead one.
        Never waits on the simulated clock, which does not advance while the planner runs."""
        checks = self.checks
        if not checks.sample_age_checked:
            return
        limit_s = checks.stale_after_s
        t_end = self.clock.now_s() + limit_s
        while self.clock.now_s() < t_end:
            last = self.monitor.last_sample_t_s
            if last is None or self.clock.now_s() - last <= 0.5 * limit_s:
                return
            await self.clock.sleep(0.001)

    async def wait_until_still(self, quiet_s: float = 0.05) -> float:
        """See :func:`hapex.runtime.motion.stops.wait_until_still`."""
        return await stops.wait_until_still(self, quiet_s)
