"""The straight-line move: the 50 Hz loop of Ruckig reference -> Jacobian step -> predicted
collision check -> pacer, for one line of the stick tip (with blended extensions).

A step that starts too late (:mod:`hapex.runtime.motion.late`) brakes the arm under control; the
line is then planned again from the measured tip to the same target and the move carries on.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from enum import Enum
from typing import TYPE_CHECKING

import numpy as np

from hapex.core.boundary import Boundary
from hapex.core.control import StepResult, StopReason, control_step
from hapex.core.grid import Index
from hapex.core.reference import LineReference, PathLimits
from hapex.runtime.motion.late import LateVerdict
from hapex.runtime.motion.late_hold import hold_or_stop
from hapex.runtime.motion.near_zones import NearSpace, merged, near_zones
from hapex.runtime.motion.outcome import (
    STOPPING_POINT_CHECKED,
    ExtendFn,
    MoveKind,
    MoveOutcome,
    PassedFn,
    retract_controller,
)
from hapex.runtime.motion.speed_profile import probe_plan
from hapex.runtime.motion.stops import ramp_within_limits

if TYPE_CHECKING:
    from hapex.runtime.motion.executor import MotionExecutor


class Ended(Enum):
    REACHED = "reached"
    STOPPED = "stopped"  # the latch tripped
    LATE = "late"  # a late step braked the arm: re-plan and carry on
    HOLD = "hold"  # repeated lateness braked it: hold at rest until on time, then carry on


@dataclass
class _LineState:
    """What carries over from one reference of the move to the next (after a late stop)."""

    target_m: np.ndarray
    open_now: frozenset[Index]
    extend: ExtendFn | None
    boundary: Boundary | None  # the unknown cell the current target heads into
    near: NearSpace | None = None  # space not known free a transit slows near
    pending: list[np.ndarray] = field(default_factory=list)  # targets passed through by extension
    steps: int = 0
    # The next boundary crossing to measure the speed at; the previous step's tip.
    crossing: np.ndarray | None = None
    prev_tip: np.ndarray | None = None


async def move_line(
    ex: MotionExecutor,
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
    """Drive the tip in a straight line to ``target_m`` and return with the arm at rest.
    With a ``boundary`` the speed is capped from just before the stick enters that cell
    (:mod:`hapex.runtime.motion.speed_profile`); with ``near`` (and no boundary), along the
    stretches where the stick passes near that space (:mod:`hapex.runtime.motion.near_zones`)."""
    target = np.asarray(target_m, dtype=float)
    ex.moves_run += 1
    q = ex.measured_q()
    start = ex.tip_m(q)
    outcome = MoveOutcome(kind, False, start, start, target)
    if ex.latch.tripped:
        outcome.stop = ex.latch.event
        return outcome
    ex.monitor.tip_position = lambda: tuple(ex.tip_m())  # type: ignore[assignment,return-value]
    ex.monitor.arm_for_move(retract=kind is MoveKind.RETRACT)
    contacts_before = len(ex.monitor.events)
    await ex.fresh_sample()
    state = _LineState(target, open_cells, extend, boundary, near)
    t_start = ex.clock.now_s()
    while True:
        history_before = len(ex.latch.history)
        ended = await _follow(
            ex, state, outcome, speed_mps, kind, on_passed, lookahead_m, rotation_ref
        )
        if ended is not Ended.LATE and ended is not Ended.HOLD:
            break
        await ex.wait_until_still()
        ex._last_qd = np.zeros(6)
        if ex.latch.history[history_before:] != [ex.latch.event]:
            break  # something else tripped while braking (a contact, a fault): stop here
        if ended is Ended.HOLD and not await hold_or_stop(ex):
            break
        ex.latch.reset()
    ex.pacer.zero(ex.clock.now_s())
    if ex.latch.tripped:
        outcome.stop = ex.latch.event
    if len(ex.monitor.events) > contacts_before:
        outcome.contact = ex.monitor.events[-1]
        if outcome.contact.tip_m is not None:
            outcome.contact_tip_m = np.asarray(outcome.contact.tip_m)
    if not outcome.reached:
        outcome.stopped_s = await ex.wait_until_still()
    ex._last_qd = np.zeros(6)
    end = ex.tip_m()
    outcome.end_m = end
    outcome.final_error_m = float(np.linalg.norm(end - outcome.target_m))
    outcome.duration_s = ex.clock.now_s() - t_start
    outcome.steps = state.steps
    if outcome.contact_tip_m is not None:
        outcome.overtravel_m = float(np.linalg.norm(end - outcome.contact_tip_m))
    outcome.path_length_m = float(np.linalg.norm(end - outcome.start_m))
    return outcome


async def _follow(
    ex: MotionExecutor,
    state: _LineState,
    outcome: MoveOutcome,
    speed_mps: float,
    kind: MoveKind,
    on_passed: PassedFn | None,
    lookahead_m: float,
    rotation_ref: np.ndarray | None,
) -> Ended:
    """One reference from the measured tip to the current target, stepped at 50 Hz until the
    target is reached, the latch trips or a step starts too late."""
    q = ex.measured_q()
    start = ex.tip_m(q)
    limits = PathLimits(speed_mps, ex.path_accel_mps2(q, state.target_m - start), ex.jerk_mps3)
    pending = state.pending
    # Re-planned with a cell still being passed (not yet known free): capped until its centre.
    still_in = 0.0
    if pending:
        u = state.target_m - start
        u = u / max(float(np.linalg.norm(u)), 1e-12)
        still_in = max(0.0, float(np.dot(pending[0] - start, u)))
    plan = probe_plan(ex, q, start, state.target_m, state.boundary, still_in)
    zones = plan.zones
    if state.near is not None:
        zones = merged(zones, near_zones(ex, q, start, state.target_m, state.near))
    ref = LineReference(start, state.target_m, limits, slow=zones)
    if state.boundary is not None:
        outcome.boundary_caps_mps.append(plan.speed_mps)
    state.crossing = plan.entry_point_m
    state.prev_tip = None  # speeds are measured within one reference
    t0 = ex.clock.now_s()
    tau = 0.0
    k = 0
    settle_deadline: float | None = None
    q_est: np.ndarray | None = None
    qd_sent = np.zeros(6)
    if ex.velocity_observer is not None:
        ex.velocity_observer.restart()
    ex._last_sent = np.zeros(6)  # every reference starts from rest
    cfg = ex.controller
    first_step = state.steps + 1
    ex._last_wanted = np.zeros(6)
    while True:
        t_k = t0 + k * ex.period_s
        await ex.clock.sleep_until(t_k)
        ex.step_wake_s.append(ex.clock.now_s())
        late_s = ex.timing.woke(t_k, ex.clock.now_s())
        k += 1
        state.steps += 1
        if ex.latch.tripped:
            return Ended.STOPPED
        if ex.late.is_late(late_s):
            # The loop fell behind: the arm ran on an old command. Brake under control (the
            # latch's listener), then re-plan from where the arm stands; repeated: stop the run.
            verdict = ex.late.record(t_k, late_s)
            if verdict is LateVerdict.ABORT:
                ex.latch.trip(StopReason.WATCHDOG, t_k, ex.late.abort_reason(t_k))
                return Ended.STOPPED
            ex.latch.trip(StopReason.LATE_STEP, t_k, ex.late.describe(late_s))
            return Ended.HOLD if verdict is LateVerdict.HOLD else Ended.LATE
        w0 = time.perf_counter()
        q = ex._observe(ex.measured_q(), q_est, qd_sent)
        if ex.velocity_observer is not None:
            ex.velocity_observer.update(ex._last_q)  # type: ignore[arg-type]
        q_est = q
        if ex.checks.failed(t_k):
            return Ended.STOPPED
        tip = ex.tip_m(q)
        # Latency: the measured joints are up to one firmware cycle old, and the command
        # acts over the next two cycles. Compare with the reference where the measurement
        # was taken; feed forward the velocity of where the command will act.
        p_ref, _, _ = ref.sample(tau - ex.measure_delay_s)
        _, v_ref, _ = ref.sample(tau + ex.command_lead_s)
        ex._track(t_k, q, tip, p_ref)
        if ex.truth_tip is not None:
            ex.true_errors_m.append(float(np.linalg.norm(ref.sample(tau)[0] - ex.truth_tip())))
        err = float(np.linalg.norm(p_ref - tip))
        outcome.max_error_m = max(outcome.max_error_m, err)
        if state.prev_tip is not None:
            step_speed = float(np.linalg.norm(tip - state.prev_tip)) / ex.period_s
            outcome.contact_speed_mps = step_speed  # the latest; kept if a contact ends it
            crossing = state.crossing
            if crossing is not None and float(np.dot(tip - crossing, ref.direction)) >= 0.0:
                outcome.boundary_speeds_mps.append(step_speed)
                state.crossing = None
        state.prev_tip = tip
        # Targets passed through by a blended extension: tip beyond them along the line.
        while pending and float(np.dot(tip - pending[0], ref.direction)) >= 0.0:
            passed = pending.pop(0)
            outcome.passed_m.append(passed)
            if on_passed is not None:
                on_passed(passed)
        remaining = float(np.linalg.norm(ref.target_m - tip))
        if state.extend is not None and remaining < lookahead_m and not pending:
            ext = state.extend(ref.target_m)
            if ext is not None:
                pending.append(ref.target_m.copy())
                p_now, _, _ = ref.sample(tau)
                # Still capped until the reference has passed the cell it is in (free only
                # from its centre on), then free until the stick enters the next cell.
                still_in = float(np.dot(ref.target_m - p_now, ref.direction))
                plan = probe_plan(
                    ex, q, p_now, ext.target_m, ext.boundary, max(still_in, 0.0), reuse=plan
                )
                if ext.boundary is not None:
                    outcome.boundary_caps_mps.append(plan.speed_mps)
                    state.crossing = plan.entry_point_m
                # (A blended extension keeps the boundary's zones only: capping its whole
                # segment as near the next cell, measured, took wall-gap seed 1 4x4x4 to 85 %:
                # BENCHMARKS 3c, eleventh session.)
                ref.retarget(tau, ext.target_m, slow=plan.zones)
                state.boundary = ext.boundary
                tau = 0.0
                state.open_now = ext.open_cells
                state.target_m = np.asarray(ext.target_m, dtype=float)
                outcome.target_m = ext.target_m
                p_ref, _, _ = ref.sample(tau - ex.measure_delay_s)
                _, v_ref, _ = ref.sample(tau + ex.command_lead_s)
                remaining = float(np.linalg.norm(ref.target_m - tip))
            else:
                state.extend = None
        if tau >= ref.duration_s:
            # Reference at rest on the target: settle on the measured position (the encoder
            # counts are ~1 mm at the tip, so fine settling is bounded in time).
            if settle_deadline is None:
                settle_deadline = t_k + ex.settle_s
            # A transit, a retract or a probe into an unknown cell (a boundary) need not settle
            # finely (outcome.FINE_SETTLE_KINDS).
            coarse = kind not in ex.fine_settle_kinds or state.boundary is not None
            end_ok = coarse and remaining <= ex.end_tolerance_m
            if (
                end_ok
                or remaining <= ex.fine_tolerance_m
                or (t_k >= settle_deadline and remaining <= ex.goal_tolerance_m)
            ):
                outcome.reached = True
                ex.timing.computed(time.perf_counter() - w0)
                return Ended.REACHED
            if t_k >= settle_deadline + 1.0:
                ex.latch.trip(
                    StopReason.TRACKING_ERROR,
                    t_k,
                    f"did not settle on target: {remaining * 1000:.1f} mm away",
                )
                return Ended.STOPPED
        R_ref = ex.rotation_ref if rotation_ref is None else rotation_ref
        step: StepResult = control_step(ex.control_model, q, p_ref, v_ref, R_ref, cfg)
        if (
            step.stop is StopReason.SINGULARITY
            and kind is MoveKind.RETRACT
            and state.steps == first_step
        ):
            # Backing out of a stop past the singular limit (outcome.retract_controller).
            eased = retract_controller(cfg, step.sigma_min)
            if eased is not None:
                cfg = eased
                step = control_step(ex.control_model, q, p_ref, v_ref, R_ref, cfg)
        if step.stop is not None:
            ex.latch.trip(step.stop, t_k, step.detail)
            return Ended.STOPPED
        q_next = q + step.qd_rad_s * ex.period_s
        problem = ex.joint_limit_violation(q_next)
        if problem:
            ex.latch.trip(StopReason.JOINT_LIMIT, t_k, problem)
            return Ended.STOPPED
        problem = ex.predict_collision(q_next, state.open_now)
        if problem is None and kind in STOPPING_POINT_CHECKED:
            # Where the arm would come to rest if the next step had to stop.
            q_stop = q + step.qd_rad_s * ex.stop_horizon_s(step.qd_rad_s)
            problem = ex.predict_collision(q_stop, state.open_now)
        if problem:
            ex.latch.trip(StopReason.COLLISION_PREDICTED, t_k, problem)
            return Ended.STOPPED
        if ex.latch.tripped:  # a contact may have arrived meanwhile
            return Ended.STOPPED
        # What the arm falls short of is sent on top (velocity observer); if that would pass a
        # joint's speed limit, the whole step slows and the reference waits for it.
        gain, slow = ex.command_gain(step.qd_rad_s)
        qd = ex.led(step.qd_rad_s * slow, gain)  # each joint led by its lag, if the arm has one
        # Two firmware cycles per step: ramp across them around the step's velocity.
        delta = 0.25 * (qd - ex._last_qd)
        delta *= ramp_within_limits(ex.arm.limits, qd * gain, delta * gain)
        first, then = ex.within_firmware_accel((qd - delta) * gain, (qd + delta) * gain)
        ex.pacer.set_command(tuple(first), ex.clock.now_s(), then_rad_s=tuple(then))
        ex.sent_points(first, then)
        ex._last_qd = qd
        qd_sent = qd
        outcome.min_speed_scale = min(outcome.min_speed_scale, step.speed_scale * slow)
        tau += ex.period_s * step.speed_scale * slow
        ex.timing.computed(time.perf_counter() - w0)
        ex.step_times_s.append(t_k)
