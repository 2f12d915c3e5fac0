"""Joint-space moves between poses (e.g. home -> the ready pose in front of the grid): a
jerk-limited Ruckig reference tracked at 50 Hz, collision-checked every step."""

from __future__ import annotations

import time

import numpy as np

from hapex.core.control import StopReason
from hapex.core.grid import Index
from hapex.runtime.motion.executor import MotionExecutor
from hapex.runtime.motion.late import LateVerdict
from hapex.runtime.motion.late_hold import hold_or_stop
from hapex.runtime.motion.moving import moving
from hapex.runtime.motion.outcome import MoveKind, MoveOutcome

#: The share of each joint's speed limit a joint move runs at (unless told otherwise).
JOINT_SPEED_SHARE = 0.5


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
    speed_fraction: float = JOINT_SPEED_SHARE,
    gain_per_s: float = 4.0,
    tolerance_rad: float = 0.004,
    retract: bool = False,
    open_cells: frozenset[Index] = frozenset(),
) -> MoveOutcome:
    """Drive the joints to ``q_target`` (collision-checked every step, contact armed). A
    contact that stops it is the outcome's ``contact`` (with the tip and the joints when it
    was read: ``contact_q_rad``). ``retract``: back along a joint move just made, the force
    watched as a line retract's is (a ceiling, not the contact thresholds), the stick allowed
    in ``open_cells`` (those it is leaving)."""
    with moving(ex.clock):
        return await _move_joints(
            ex, q_target, speed_fraction, gain_per_s, tolerance_rad, retract, open_cells
        )


async def _move_joints(
    ex: MotionExecutor,
    q_target: np.ndarray,
    speed_fraction: float,
    gain_per_s: float,
    tolerance_rad: float,
    retract: bool = False,
    open_cells: frozenset[Index] = frozenset(),
) -> MoveOutcome:
    """The joint move with the line move's rules: the reference advances one period per step
    (a stalled loop never catches up in a burst), every command is clipped to
    ``speed_fraction`` of the joint limits, and a late step brakes the arm, after which the
    move is planned again from the measured joints (:mod:`hapex.runtime.motion.late`)."""
    q0 = ex.measured_q()
    q_goal = q0 + ex.model.joint_delta(q0, np.asarray(q_target, float))  # type: ignore[attr-defined]
    lim = ex.arm.limits
    speed = np.asarray(lim.speed_rad_s) * speed_fraction
    accel = np.asarray(lim.accel_rad_s2) * 0.5
    start = ex.tip_m(q0)
    kind = MoveKind.RETRACT if retract else MoveKind.TRANSIT
    outcome = MoveOutcome(kind, False, start, start, ex.tip_m(q_goal))
    if ex.latch.tripped:
        outcome.stop = ex.latch.event
        return outcome
    ex.monitor.tip_position = lambda: tuple(ex.tip_m())  # type: ignore[assignment,return-value]
    ex.monitor.arm_for_move(retract=retract)
    contacts_before = len(ex.monitor.events)
    half_lat = 0.5 * ex.monitor.cfg.lateral_threshold_n
    half_ax = 0.5 * ex.monitor.cfg.axial_threshold_n
    await ex.fresh_sample()
    t_start = ex.clock.now_s()
    steps = 0
    while True:  # one reference per pass: the first, and one after each late stop
        history_before = len(ex.latch.history)
        q_from = ex.measured_q()
        ref = JointMove(q_from, q_goal, speed, accel, accel * 10.0)
        t0 = ex.clock.now_s()
        tau = 0.0
        k = 0
        late = hold = False
        if ex.velocity_observer is not None:
            ex.velocity_observer.restart()
        while True:
            t_k = t0 + k * ex.period_s
            await ex.clock.sleep_until(t_k)
            late_s = ex.timing.woke(t_k, ex.clock.now_s())
            k += 1
            steps += 1
            if ex.latch.tripped:
                if len(ex.monitor.events) > contacts_before and outcome.contact_q_rad is None:
                    outcome.contact_q_rad = ex.measured_q()
                break
            if ex.late.is_late(late_s):
                verdict = ex.late.record(t_k, late_s)
                if verdict is LateVerdict.ABORT:
                    ex.latch.trip(StopReason.WATCHDOG, t_k, ex.late.abort_reason(t_k))
                else:
                    ex.latch.trip(StopReason.LATE_STEP, t_k, ex.late.describe(late_s))
                    late = True
                    hold = verdict is LateVerdict.HOLD
                break
            w0 = time.perf_counter()
            q = ex.measured_q()
            f = ex.monitor.last_force_n
            outcome.joint_path.append(
                (q, float(np.hypot(f[0], f[1])) < half_lat and abs(f[2]) < half_ax)
            )
            if ex.checks.failed(t_k):
                break
            if ex.velocity_observer is not None:
                ex.velocity_observer.update(q)  # joint moves teach it too (a session's first)
            q_ref, v_ref = ref.sample(tau)
            ex._track(t_k, q, ex.tip_m(q), ex.tip_m(q_ref))
            err = q_ref - q
            if tau >= ref.duration_s and float(np.max(np.abs(q_goal - q))) <= tolerance_rad:
                outcome.reached = True
                ex.timing.computed(time.perf_counter() - w0)
                break
            if tau >= ref.duration_s + 2.0:
                ex.latch.trip(StopReason.TRACKING_ERROR, t_k, "joint move did not settle")
                break
            qd = v_ref + gain_per_s * err
            # One speed clip for every move: the fraction of the limits this move may use.
            qd *= min(1.0, float(np.min(speed / np.maximum(np.abs(qd), 1e-12))))
            q_next = q + qd * ex.period_s
            problem = ex.joint_limit_violation(q_next)
            if problem:
                ex.latch.trip(StopReason.JOINT_LIMIT, t_k, problem)
                break
            problem = ex.predict_collision(q_next, open_cells)
            if problem is None and not retract:
                # Where it would come to rest if it had to stop (a retract backs out along
                # the path just made, as a line retract does: its next step alone).
                problem = ex.predict_collision(q + qd * ex.stop_horizon_s(qd), open_cells)
            if problem:
                ex.latch.trip(StopReason.COLLISION_PREDICTED, t_k, problem)
                break
            gain, slow = ex.command_gain(qd)
            qd = qd * slow
            ex.pacer.set_command(tuple(qd * gain), ex.clock.now_s())
            ex._last_qd = qd
            tau += ex.period_s
            ex.timing.computed(time.perf_counter() - w0)
        if not late:
            break
        await ex.wait_until_still()
        ex._last_qd = np.zeros(6)
        if ex.latch.history[history_before:] != [ex.latch.event]:
            break  # something else tripped while braking: stop here
        if hold and not await hold_or_stop(ex):
            break
        ex.latch.reset()
    ex.pacer.zero(ex.clock.now_s())
    if ex.latch.tripped:
        outcome.stop = ex.latch.event
    if len(ex.monitor.events) > contacts_before:
        outcome.contact = ex.monitor.events[-1]
        if outcome.contact.tip_m is not None:
            outcome.contact_tip_m = np.asarray(outcome.contact.tip_m)
        if outcome.contact_q_rad is None:
            outcome.contact_q_rad = ex.measured_q()
    if not outcome.reached:
        outcome.stopped_s = await ex.wait_until_still()
    ex._last_qd = np.zeros(6)
    outcome.end_m = ex.tip_m()
    outcome.duration_s = ex.clock.now_s() - t_start
    outcome.steps = steps
    return outcome
