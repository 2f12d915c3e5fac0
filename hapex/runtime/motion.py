"""The 50 Hz motion loop: Ruckig reference -> Jacobian step -> predicted collision check -> pacer.

One call of :meth:`MotionExecutor.move_line` drives the stick tip along a straight line. Each
control period (20 ms) it reads the measured joints, samples the reference, runs the controller
step, predicts the configuration one step ahead and checks it against the collision scene, then
hands the joint velocities to the pacer, which streams them to the arm every 10 ms (two points per
step). Any stop (contact from the sensor task, predicted collision, singularity, tracking error,
joint limit, operator) is latched; the loop then commands zero and waits for the arm to stand
still before it returns, so the caller always gets a resting arm and a measured overtravel.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from drivers.kinova.arm import Arm
from drivers.kinova.pacer import VelocityPacer
from hapex.core.collision import CollisionScene
from hapex.core.control import ControllerConfig, StepResult, StopReason, control_step
from hapex.core.grid import Index
from hapex.core.kinematics import ArmModel
from hapex.core.reference import LineReference, PathLimits
from hapex.runtime.clock import Clock
from hapex.runtime.contact import ContactEvent, ContactMonitor
from hapex.runtime.stop import StopEvent, StopLatch


class MoveKind(str, Enum):
    PROBE = "probe"  # into one unknown cell, at probe speed, contact armed
    TRANSIT = "transit"  # through known-free cells, at transit speed, contact armed
    RETRACT = "retract"  # back along the path just travelled, contact not re-armed
    JOG = "jog"


# Moves whose stopping point (not just the next step) is checked for collisions: those that
# head into space not known free at probe or jog speed, where a stop must not carry the stick
# into it. Transits and retracts run through known-free cells on lines checked before they
# start; at transit speed (0.2 m/s) their stopping distance (about 2 cm) would refuse every
# transit past an unknown cell the stick clears by less (seen on the 10x10x6 benchmark run).
_STOPPING_POINT_CHECKED = frozenset({MoveKind.PROBE, MoveKind.JOG})


@dataclass(frozen=True)
class Extension:
    """A further collinear target handed to a running move (blend, no stop)."""

    target_m: np.ndarray
    open_cells: frozenset[Index]


ExtendFn = Callable[[np.ndarray], Extension | None]
PassedFn = Callable[[np.ndarray], None]


@dataclass
class MoveOutcome:
    kind: MoveKind
    reached: bool
    start_m: np.ndarray
    end_m: np.ndarray
    target_m: np.ndarray
    stop: StopEvent | None = None
    contact: ContactEvent | None = None
    contact_tip_m: np.ndarray | None = None
    overtravel_m: float = 0.0
    max_error_m: float = 0.0
    final_error_m: float = 0.0
    duration_s: float = 0.0
    path_length_m: float = 0.0
    steps: int = 0
    min_speed_scale: float = 1.0
    passed_m: list[np.ndarray] = field(default_factory=list)

    @property
    def reason(self) -> StopReason | None:
        return self.stop.reason if self.stop else None


@dataclass(frozen=True)
class TrajectoryPoint:
    t_s: float
    q_rad: tuple[float, ...]
    tip_m: tuple[float, float, float]
    ref_m: tuple[float, float, float]


class MotionExecutor:
    """Runs straight-line moves of the stick tip on a rig's arm, pacer, clock and scene."""

    def __init__(
        self,
        model: ArmModel,
        arm: Arm,
        pacer: VelocityPacer,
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
        self.step_compute_s: list[float] = []
        self.step_times_s: list[float] = []
        self.step_wake_s: list[float] = []  # when each step actually started (clock time)
        self.tool_path_m = 0.0
        self.moves_run = 0  # straight-line moves; each ends with the arm at rest
        self._last_tip: np.ndarray | None = None
        self.settle_timeout_s = 3.0
        self.observer_gain = 0.3
        self.joint_accel_share = 0.5
        self._counts_rad = np.asarray(arm.limits.encoder_resolution_rad, dtype=float)
        # The second level of the dead-man: a step starting this late stops the move.
        self.watchdog_s = 1.5 * period_s
        # Ground truth (simulated rig only): the true tip position, for benchmarks.
        self.truth_tip: Callable[[], np.ndarray] | None = None
        self.true_errors_m: list[float] = []

    # -- measurement ------------------------------------------------------------------------
    def measured_q(self) -> np.ndarray:
        q = np.asarray(self.arm.read_joint_positions_rad(), dtype=float)
        self._last_q = q
        return q

    def tip_m(self, q: np.ndarray | None = None) -> np.ndarray:
        q = self.measured_q() if q is None else q
        return np.asarray(self.model.fk_tip(q)[:3, 3], dtype=float)  # type: ignore[attr-defined]

    def _track(self, t_s: float, q: np.ndarray, tip: np.ndarray, ref: np.ndarray) -> None:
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
        was sent)."""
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
        firmware's acceleration limit (which would truncate the command)."""
        n = float(np.linalg.norm(direction))
        if n < 1e-9:
            return self.accel_mps2
        twist = np.zeros(6)
        twist[:3] = direction / n
        J = self.model.tip_jacobian(q)  # type: ignore[attr-defined]
        qdd_per_mps2 = np.abs(np.linalg.lstsq(J, twist, rcond=None)[0])
        limit = np.asarray(self.arm.limits.accel_rad_s2) * self.joint_accel_share
        worst = float(np.max(qdd_per_mps2 / limit))
        return self.accel_mps2 if worst <= 0 else min(self.accel_mps2, 1.0 / worst)

    # -- safety checks --------------------------------------------------------------------------
    def predict_collision(self, q_next: np.ndarray, open_cells: frozenset[Index]) -> str | None:
        if self.scene is None:
            return None
        caps = self.model.collision_capsules(q_next)  # type: ignore[attr-defined]
        report = self.scene.check_open(caps, open_cells)
        return report.describe() if report.collides else None

    def stop_horizon_s(self, qd_rad_s: np.ndarray) -> float:
        """How long, at the joint velocities ``qd_rad_s`` (rad/s), the arm may keep moving if
        the next step stops it: this step's period, one firmware cycle of measurement age and
        one before the zero point is consumed, then the firmware's deceleration at its
        acceleration limit (``|qd| / 2a`` of travel time per joint, the slowest joint counts)."""
        lim = self.arm.limits
        decel_s = max(
            abs(float(v)) / (2.0 * a) for v, a in zip(qd_rad_s, lim.accel_rad_s2, strict=True)
        )
        return self.period_s + 2.0 * lim.cycle_period_s + decel_s

    def _ramp_within_limits(self, qd_rad_s: np.ndarray, delta_rad_s: np.ndarray) -> float:
        """The factor in [0, 1] for the ramp ``qd +- delta`` that keeps both points within
        the joint speed limits (``qd`` itself already is: the controller scaled it)."""
        limit = np.asarray(self.arm.limits.speed_rad_s, dtype=float)
        peak = np.abs(qd_rad_s) + np.abs(delta_rad_s)
        over = (peak > limit) & (np.abs(delta_rad_s) > 0.0)
        if not np.any(over):
            return 1.0
        room = np.maximum(limit[over] - np.abs(qd_rad_s[over]), 0.0)
        return float(np.min(room / np.abs(delta_rad_s[over])))

    def joint_limit_violation(self, q_next: np.ndarray) -> str | None:
        lo = self.model.lower_rad  # type: ignore[attr-defined]
        hi = self.model.upper_rad  # type: ignore[attr-defined]
        bad = np.nonzero((q_next < lo) | (q_next > hi))[0]
        if bad.size:
            j = int(bad[0])
            return f"joint {j + 1} would leave its limits ({np.degrees(q_next[j]):.1f} deg)"
        return None

    # -- the loop ---------------------------------------------------------------------------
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
    ) -> MoveOutcome:
        """Drive the tip in a straight line to ``target_m`` and return with the arm at rest."""
        import time

        target = np.asarray(target_m, dtype=float)
        self.moves_run += 1
        q = self.measured_q()
        start = self.tip_m(q)
        limits = PathLimits(speed_mps, self.path_accel_mps2(q, target - start), self.jerk_mps3)
        ref = LineReference(start, target, limits)
        outcome = MoveOutcome(kind, False, start, start, target)
        if self.latch.tripped:
            outcome.stop = self.latch.event
            return outcome
        self.monitor.armed = kind is not MoveKind.RETRACT
        self.monitor.tip_position = lambda: tuple(self.tip_m())  # type: ignore[assignment,return-value]
        contacts_before = len(self.monitor.events)
        t0 = self.clock.now_s()
        tau = 0.0
        k = 0
        settle_deadline: float | None = None
        open_now = open_cells
        pending: list[np.ndarray] = []  # targets passed through by extension
        q_est: np.ndarray | None = None
        qd_sent = np.zeros(6)
        while True:
            t_k = t0 + k * self.period_s
            await self.clock.sleep_until(t_k)
            self.step_wake_s.append(self.clock.now_s())
            k += 1
            if self.latch.tripped:
                break
            late_s = self.clock.now_s() - t_k
            if late_s > self.watchdog_s:
                # The loop itself fell behind: the arm would run on a stale command.
                self.latch.trip(
                    StopReason.WATCHDOG,
                    t_k,
                    f"control step started {late_s * 1000:.0f} ms late (limit "
                    f"{self.watchdog_s * 1000:.0f} ms)",
                )
                break
            w0 = time.perf_counter()
            q = self._observe(self.measured_q(), q_est, qd_sent)
            q_est = q
            tip = self.tip_m(q)
            # Latency: the measured joints are up to one firmware cycle old, and the command
            # acts over the next two cycles. Compare with the reference where the measurement
            # was taken; feed forward the velocity of where the command will act.
            p_ref, _, _ = ref.sample(tau - self.measure_delay_s)
            _, v_ref, _ = ref.sample(tau + self.command_lead_s)
            self._track(t_k, q, tip, p_ref)
            if self.truth_tip is not None:
                self.true_errors_m.append(
                    float(np.linalg.norm(ref.sample(tau)[0] - self.truth_tip()))
                )
            err = float(np.linalg.norm(p_ref - tip))
            outcome.max_error_m = max(outcome.max_error_m, err)
            # Targets passed through by a blended extension: tip beyond them along the line.
            while pending and float(np.dot(tip - pending[0], ref.direction)) >= 0.0:
                passed = pending.pop(0)
                outcome.passed_m.append(passed)
                if on_passed is not None:
                    on_passed(passed)
            remaining = float(np.linalg.norm(ref.target_m - tip))
            if extend is not None and remaining < lookahead_m and not pending:
                ext = extend(ref.target_m)
                if ext is not None:
                    pending.append(ref.target_m.copy())
                    ref.retarget(tau, ext.target_m)
                    tau = 0.0
                    open_now = ext.open_cells
                    outcome.target_m = ext.target_m
                    p_ref, _, _ = ref.sample(tau - self.measure_delay_s)
                    _, v_ref, _ = ref.sample(tau + self.command_lead_s)
                    remaining = float(np.linalg.norm(ref.target_m - tip))
                else:
                    extend = None
            if tau >= ref.duration_s:
                # Reference at rest on the target: settle on the measured position (the encoder
                # counts are ~1 mm at the tip, so fine settling is bounded in time).
                if settle_deadline is None:
                    settle_deadline = t_k + self.settle_s
                if remaining <= self.fine_tolerance_m or (
                    t_k >= settle_deadline and remaining <= self.goal_tolerance_m
                ):
                    outcome.reached = True
                    self.step_compute_s.append(time.perf_counter() - w0)
                    break
                if t_k >= settle_deadline + 1.0:
                    self.latch.trip(
                        StopReason.TRACKING_ERROR,
                        t_k,
                        f"did not settle on target: {remaining * 1000:.1f} mm away",
                    )
                    break
            step: StepResult = control_step(
                self.model,
                q,
                p_ref,
                v_ref,
                self.rotation_ref if rotation_ref is None else rotation_ref,
                self.controller,  # type: ignore[arg-type]
            )
            if step.stop is not None:
                self.latch.trip(step.stop, t_k, step.detail)
                break
            q_next = q + step.qd_rad_s * self.period_s
            problem = self.joint_limit_violation(q_next)
            if problem:
                self.latch.trip(StopReason.JOINT_LIMIT, t_k, problem)
                break
            problem = self.predict_collision(q_next, open_now)
            if problem is None and kind in _STOPPING_POINT_CHECKED:
                # Where the arm would come to rest if the next step had to stop.
                q_stop = q + step.qd_rad_s * self.stop_horizon_s(step.qd_rad_s)
                problem = self.predict_collision(q_stop, open_now)
            if problem:
                self.latch.trip(StopReason.COLLISION_PREDICTED, t_k, problem)
                break
            if self.latch.tripped:  # a contact may have arrived meanwhile
                break
            # Two firmware cycles per step: ramp across them around the step's velocity.
            delta = 0.25 * (step.qd_rad_s - self._last_qd)
            delta *= self._ramp_within_limits(step.qd_rad_s, delta)
            self.pacer.set_command(
                tuple(step.qd_rad_s - delta),
                self.clock.now_s(),
                then_rad_s=tuple(step.qd_rad_s + delta),
            )
            self._last_qd = step.qd_rad_s
            qd_sent = step.qd_rad_s
            outcome.min_speed_scale = min(outcome.min_speed_scale, step.speed_scale)
            tau += self.period_s * step.speed_scale
            self.step_compute_s.append(time.perf_counter() - w0)
            self.step_times_s.append(t_k)
        self.pacer.zero(self.clock.now_s())
        if self.latch.tripped:
            outcome.stop = self.latch.event
        if len(self.monitor.events) > contacts_before:
            outcome.contact = self.monitor.events[-1]
            if outcome.contact.tip_m is not None:
                outcome.contact_tip_m = np.asarray(outcome.contact.tip_m)
        if not outcome.reached:
            await self.wait_until_still()
        self._last_qd = np.zeros(6)
        end = self.tip_m()
        outcome.end_m = end
        outcome.final_error_m = float(np.linalg.norm(end - outcome.target_m))
        outcome.duration_s = self.clock.now_s() - t0
        outcome.steps = k
        if outcome.contact_tip_m is not None:
            outcome.overtravel_m = float(np.linalg.norm(end - outcome.contact_tip_m))
        outcome.path_length_m = float(np.linalg.norm(end - start))
        return outcome

    async def wait_until_still(self, quiet_s: float = 0.05) -> None:
        """Command zero until the arm must have stopped and the joints read unchanged.

        The firmware decelerates at its acceleration limit, so the arm needs at least
        ``max |qd| / accel`` plus one queued cycle; then the readings must hold for ``quiet_s``
        (encoder counts are coarse, so a short quiet time alone could hide slow motion).
        """
        limits = self.arm.limits
        decel_s = max(abs(v) / a for v, a in zip(self._last_qd, limits.accel_rad_s2, strict=True))
        t_min = self.clock.now_s() + decel_s + 2 * limits.cycle_period_s
        t_end = self.clock.now_s() + self.settle_timeout_s
        last = self.measured_q()
        quiet_since = self.clock.now_s()
        while self.clock.now_s() < t_end:
            self.pacer.zero(self.clock.now_s())
            await self.clock.sleep(limits.cycle_period_s)
            q = self.measured_q()
            now = self.clock.now_s()
            if float(np.max(np.abs(q - last))) > 0.0:
                quiet_since = now
            last = q
            if now >= t_min and now - quiet_since >= quiet_s:
                return


class JointMove:
    """A jerk-limited joint-space reference (Ruckig, 6 DoF) for moves between poses, e.g. from
    home to the ready pose in front of the grid. Continuous joints take the short way round."""

    def __init__(
        self,
        q_start: np.ndarray,
        q_target: np.ndarray,
        speed_rad_s: np.ndarray,
        accel_rad_s2: np.ndarray,
        jerk_rad_s3: np.ndarray,
    ) -> None:
        from ruckig import InputParameter, Result, Ruckig, Synchronization, Trajectory

        self._traj = Trajectory(6)
        inp = InputParameter(6)
        inp.current_position = np.asarray(q_start, float).tolist()
        inp.current_velocity = [0.0] * 6
        inp.current_acceleration = [0.0] * 6
        inp.target_position = np.asarray(q_target, float).tolist()
        inp.target_velocity = [0.0] * 6
        inp.target_acceleration = [0.0] * 6
        inp.max_velocity = np.asarray(speed_rad_s, float).tolist()
        inp.max_acceleration = np.asarray(accel_rad_s2, float).tolist()
        inp.max_jerk = np.asarray(jerk_rad_s3, float).tolist()
        inp.synchronization = Synchronization.Time
        result = Ruckig(6).calculate(inp, self._traj)
        if result not in (Result.Working, Result.Finished):
            from hapex.errors import KinematicsError

            raise KinematicsError(f"Ruckig could not plan the joint move: {result}")
        self.duration_s = float(self._traj.duration)

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        p, v, _ = self._traj.at_time(min(max(t_s, 0.0), self.duration_s))
        return np.asarray(p), np.asarray(v)


async def move_joints(
    ex: MotionExecutor,
    q_target: np.ndarray,
    speed_fraction: float = 0.5,
    gain_per_s: float = 4.0,
    tolerance_rad: float = 0.004,
) -> MoveOutcome:
    """Drive the joints to ``q_target`` (collision-checked every step, contact armed)."""
    import time

    q0 = ex.measured_q()
    q_goal = q0 + ex.model.joint_delta(q0, np.asarray(q_target, float))  # type: ignore[attr-defined]
    lim = ex.arm.limits
    speed = np.asarray(lim.speed_rad_s) * speed_fraction
    accel = np.asarray(lim.accel_rad_s2) * 0.5
    ref = JointMove(q0, q_goal, speed, accel, accel * 10.0)
    start = ex.tip_m(q0)
    outcome = MoveOutcome(MoveKind.TRANSIT, False, start, start, ex.tip_m(q_goal))
    if ex.latch.tripped:
        outcome.stop = ex.latch.event
        return outcome
    ex.monitor.armed = True
    t0 = ex.clock.now_s()
    k = 0
    while True:
        t_k = t0 + k * ex.period_s
        await ex.clock.sleep_until(t_k)
        k += 1
        if ex.latch.tripped:
            break
        w0 = time.perf_counter()
        q = ex.measured_q()
        q_ref, v_ref = ref.sample(t_k - t0)
        ex._track(t_k, q, ex.tip_m(q), ex.tip_m(q_ref))
        err = q_ref - q
        if t_k - t0 >= ref.duration_s and float(np.max(np.abs(q_goal - q))) <= tolerance_rad:
            outcome.reached = True
            break
        if t_k - t0 >= ref.duration_s + 2.0:
            ex.latch.trip(StopReason.TRACKING_ERROR, t_k, "joint move did not settle")
            break
        qd = v_ref + gain_per_s * err
        qd *= min(1.0, float(np.min(np.asarray(lim.speed_rad_s) / np.maximum(np.abs(qd), 1e-12))))
        q_next = q + qd * ex.period_s
        problem = ex.joint_limit_violation(q_next)
        if problem:
            ex.latch.trip(StopReason.JOINT_LIMIT, t_k, problem)
            break
        problem = ex.predict_collision(q_next, frozenset())
        if problem is None:
            problem = ex.predict_collision(q + qd * ex.stop_horizon_s(qd), frozenset())
        if problem:
            ex.latch.trip(StopReason.COLLISION_PREDICTED, t_k, problem)
            break
        ex.pacer.set_command(qd, ex.clock.now_s())
        ex._last_qd = qd
        ex.step_compute_s.append(time.perf_counter() - w0)
    ex.pacer.zero(ex.clock.now_s())
    if ex.latch.tripped:
        outcome.stop = ex.latch.event
    if not outcome.reached:
        await ex.wait_until_still()
    ex._last_qd = np.zeros(6)
    outcome.end_m = ex.tip_m()
    outcome.duration_s = ex.clock.now_s() - t0
    outcome.steps = k
    return outcome
