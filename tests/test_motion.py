"""The motion layer's safety behaviours, on the pure core and on the simulated rig (SimClock).

Issue 4, "Done when": collision refusal, singularity stop, speed scaling, contact stop and
retract, exact 10 ms pacing. Every rig test checks ground truth (the mock arm's unquantised
joints), not what the loop believes.
"""

from __future__ import annotations

import asyncio

import numpy as np
import pytest
from simrig import (
    EMPTY,
    distance_to_line,
    grid,
    make_rig,
    mock_of,
    model,
    profile,
    ready_q,
    record_firmware,
    run_on,
    solve,
    true_q,
    true_tip,
)

from drivers.kinova.mock import MockArm
from drivers.kinova.pacer import ZERO, VelocityPacer
from hapex.core.approach import Refusal, check_line
from hapex.core.collision import CollisionScene
from hapex.core.control import (
    ControllerConfig,
    StopReason,
    control_step,
    damped_pinv_apply,
)
from hapex.core.reach import compute_reach
from hapex.core.world import Box, World
from hapex.runtime.contact import classify_force
from hapex.runtime.motion import MoveKind, move_joints

# -- collision refusal ---------------------------------------------------------------------

# On the 4x4x2 grid, the cell (1, 1, 0) of the nearest layer and the cell (1, 1, 1) behind it.
NEAR = (1, 1, 0)
FAR = (1, 1, 1)


def _scene(g):  # type: ignore[no-untyped-def]
    lo, hi = model().body_box()
    return CollisionScene(g, lo, hi, body_exempt=model().body_exempt_capsules())


def _front_of(g, index):  # type: ignore[no-untyped-def]
    return np.asarray(g.center_m(index)) - np.array([g.cell_size_m, 0.0, 0.0])


def test_check_line_refuses_an_approach_through_an_unknown_cell_and_names_it() -> None:
    g = grid((4, 4, 2))
    scene = _scene(g)
    # Everything known free except the target and the one cell in front of it.
    scene.sync_free(set(g.indices()) - {NEAR, FAR})
    q_front = solve(_front_of(g, NEAR))
    far = np.asarray(g.center_m(FAR))

    refused = check_line(model(), scene, q_front, far, {FAR})
    assert not refused.ok
    assert refused.reason is Refusal.NO_COLLISION_FREE_CONFIGURATION
    assert "tool_stick" in refused.detail and f"cell {NEAR}" in refused.detail
    assert 0.0 < refused.fraction < 1.0  # refused on the way, not at the start

    # Opening only the near cell (a probe of it) is fine: the stick may enter its target.
    assert check_line(model(), scene, q_front, np.asarray(g.center_m(NEAR)), {NEAR}).ok

    # Once the near cell is known free, the same line into the far cell passes.
    scene.set_free(NEAR)
    passed = check_line(model(), scene, q_front, far, {FAR})
    assert passed.ok and passed.reason is None
    np.testing.assert_allclose(model().fk_tip(passed.q_end)[:3, 3], far, atol=1e-4)
    # ... and is refused again when the far cell is not open to the stick.
    assert not check_line(model(), scene, q_front, far, ()).ok


def test_move_into_unknown_space_stops_before_the_true_arm_touches_it() -> None:
    """A probe of the far cell launched from outside the grid would drag the stick through the
    unknown near cell: the loop predicts it, stops with COLLISION_PREDICTED, and the arm comes
    to rest (firmware deceleration included) with nothing in the unknown cell."""
    g = grid((4, 4, 2))
    front = _front_of(g, NEAR)
    rig, clock = make_rig(EMPTY, g, solve(front))
    clear_all_the_way: list[bool] = []
    truth = _scene(g)

    def check_truth() -> None:
        caps = model().collision_capsules(true_q(rig))
        clear_all_the_way.append(not truth.check_open(caps, {FAR}).collides)

    record_firmware(rig, check_truth)
    out = run_on(
        rig,
        clock,
        lambda: rig.executor.move_line(
            np.asarray(g.center_m(FAR)), 0.1, MoveKind.PROBE, frozenset({FAR})
        ),
    )
    assert not out.reached
    assert out.reason is StopReason.COLLISION_PREDICTED
    assert f"cell {NEAR}" in out.stop.detail  # type: ignore[union-attr]
    assert mock_of(rig).velocities_rad_s == ZERO  # at rest when the move returns
    assert clear_all_the_way and all(clear_all_the_way), "the true arm entered unknown space"
    # It did move towards the grid before stopping (the refusal is not at the start).
    assert float(np.linalg.norm(true_tip(rig) - front)) > 0.005


def test_transit_past_unknown_cells_on_an_accepted_line_is_not_refused() -> None:
    """The other side of the stopping-point check: a transit at transit speed up a known-free
    column of the 10x10x6 grid, past unknown cells the stick clears by less than its stopping
    distance, on a line check_line accepts, runs to its end (checked one step ahead). The
    stopping-point check is for probes and jogs; on transits it refused this move and aborted
    the 10x10x6 benchmark run."""
    g = grid((10, 10, 6))
    q0 = solve(np.asarray(g.center_m((9, 4, 2))), reach_seed(g, (9, 4, 2)))
    unknown = {(8, 4, 2), (8, 5, 2), (8, 6, 2), (8, 7, 2)}
    target = np.asarray(g.center_m((9, 7, 2)))
    rig, clock = make_rig(EMPTY, g, q0)
    assert rig.scene is not None
    rig.scene.sync_free(set(g.indices()) - unknown)
    assert check_line(model(), rig.scene, q0, target, ()).ok
    speed = profile().motion.transit_speed_mps
    out = run_on(rig, clock, lambda: rig.executor.move_line(target, speed, MoveKind.TRANSIT))
    assert out.reached, out.stop
    # The same move as a probe is refused: its stopping point would reach into (8, 6, 2). On
    # the ideal arm, which reaches transit speed there; the calibrated arm's wrist (joint 4
    # reaches 71 % of a command) holds the probe to about 0.13 m/s, whose stopping point
    # clears the cell.
    rig2, clock2 = make_rig(EMPTY, g, q0, mock_dynamics="ideal")
    assert rig2.scene is not None
    rig2.scene.sync_free(set(g.indices()) - unknown)
    probe = run_on(rig2, clock2, lambda: rig2.executor.move_line(target, speed, MoveKind.PROBE))
    assert probe.reason is StopReason.COLLISION_PREDICTED
    assert "cell (8, 6, 2)" in probe.stop.detail  # type: ignore[union-attr]


def reach_seed(g, index):  # type: ignore[no-untyped-def]
    """The IK table's solution for ``index`` (the branch the explorer uses)."""
    q = compute_reach(model(), g, ready_q()).q_of(index)
    assert q is not None
    return q


def test_joint_move_into_unknown_space_stops_before_the_true_arm_touches_it() -> None:
    """The same for a joint-space move (the move to the front of the grid): towards the pose
    with the tip in the far cell, the stick would sweep the unknown near cell."""
    g = grid((4, 4, 2))
    q_front = solve(_front_of(g, NEAR))
    rig, clock = make_rig(EMPTY, g, q_front)
    truth = _scene(g)
    clear: list[bool] = []
    record_firmware(
        rig,
        lambda: clear.append(
            not truth.check_open(model().collision_capsules(true_q(rig)), ()).collides
        ),
    )
    q_far = solve(np.asarray(g.center_m(FAR)), q_front)
    out = run_on(rig, clock, lambda: move_joints(rig.executor, q_far))
    assert out.reason is StopReason.COLLISION_PREDICTED and not out.reached
    assert mock_of(rig).velocities_rad_s == ZERO
    assert clear and all(clear), "the true arm entered unknown space"
    assert float(np.linalg.norm(true_tip(rig) - _front_of(g, NEAR))) > 0.005


# -- singularity ---------------------------------------------------------------------------

# At the exploring orientation, the line at 0.35 m height drawn back from x = 0.70 m towards the
# base runs into the straight-wrist singularity near x = 0.45 m (found by scanning sigma_min).
SING_START = np.array([0.70, 0.0, 0.35])
SING_END = np.array([0.40, 0.0, 0.35])


def _sigma_profile(n: int = 60) -> tuple[list[float], list[np.ndarray]]:
    q = solve(SING_START)
    sig, qs = [], []
    for s in np.linspace(0.0, 1.0, n + 1):
        ik = model().ik_tip(SING_START + s * (SING_END - SING_START), q)
        if not ik.converged:
            break
        q = ik.q
        qs.append(q)
        sig.append(float(np.linalg.svd(model().tip_jacobian(q), compute_uv=False)[-1]))
    return sig, qs


def test_the_scanned_line_really_approaches_a_singularity() -> None:
    sig, _ = _sigma_profile()
    bound = profile().motion.singular_value_min
    assert sig[0] > 5 * bound  # well conditioned where it starts
    assert min(sig) < bound  # and below the stop bound on the way


def test_control_step_at_a_singular_configuration_commands_zero_with_the_reason() -> None:
    sig, qs = _sigma_profile()
    q = qs[int(np.argmin(sig))]
    cfg = ControllerConfig(singular_value_min=profile().motion.singular_value_min)
    T = model().fk_tip(q)
    step = control_step(model(), q, T[:3, 3], np.array([-0.1, 0.0, 0.0]), T[:3, :3], cfg)
    assert step.stop is StopReason.SINGULARITY
    assert step.sigma_min < cfg.singular_value_min
    assert "singular value" in step.detail
    assert not np.any(step.qd_rad_s)
    # The same request from the well-conditioned start moves.
    T0 = model().fk_tip(qs[0])
    ok = control_step(model(), qs[0], T0[:3, 3], np.array([-0.1, 0.0, 0.0]), T0[:3, :3], cfg)
    assert ok.stop is None and np.any(ok.qd_rad_s)


def test_check_line_refuses_the_line_through_the_singularity() -> None:
    chk = check_line(model(), None, solve(SING_START), SING_END)
    assert not chk.ok
    assert chk.reason is Refusal.SINGULARITY
    assert "singular" in chk.detail or "jump" in chk.detail
    # The first part of the line, before the singularity, is fine.
    assert check_line(model(), None, solve(SING_START), np.array([0.55, 0.0, 0.35])).ok


def test_move_through_the_singularity_stops_with_singularity_and_zero_command() -> None:
    rig, clock = make_rig(EMPTY, None, solve(SING_START))
    at_trip: list[tuple[float, ...]] = []
    rig.latch.on_trip(lambda _e: at_trip.append(rig.pacer.current(clock.now_s())))
    out = run_on(rig, clock, lambda: rig.executor.move_line(SING_END, 0.1, MoveKind.JOG))
    assert out.reason is StopReason.SINGULARITY
    assert not out.reached
    assert at_trip == [ZERO]  # zero from the moment of the stop
    assert mock_of(rig).velocities_rad_s == ZERO
    # It stopped short of the target, past the well-conditioned part of the line.
    x_end = float(true_tip(rig)[0])
    assert 0.40 + 0.01 < x_end < 0.50


def test_a_move_stopped_at_the_singular_limit_backs_out_by_its_retract() -> None:
    """Braking carries the arm a little past the point where a move stopped on the singular
    limit, so a move back under the same limit stops at once (a real-clock transit stopped at
    0.0200, its retract at 0.0198, and the run ended); a retract runs with the limit eased to
    where it starts (hapex.runtime.motion.outcome.retract_controller) and gets back."""
    rig, clock = make_rig(EMPTY, None, solve(SING_START))
    ex = rig.executor
    sigma_rest: list[float] = []

    async def stop_then_back():  # type: ignore[no-untyped-def]
        out = await ex.move_line(SING_END, 0.1, MoveKind.JOG)
        q_rest = ex.measured_q()
        sigma_rest.append(float(np.linalg.svd(model().tip_jacobian(q_rest), compute_uv=False)[-1]))
        rig.latch.reset()
        as_transit = await ex.move_line(SING_START, 0.05, MoveKind.TRANSIT)
        rig.latch.reset()
        as_retract = await ex.move_line(SING_START, 0.05, MoveKind.RETRACT)
        return out, as_transit, as_retract

    out, as_transit, as_retract = run_on(rig, clock, stop_then_back)
    assert out.reason is StopReason.SINGULARITY
    assert sigma_rest[0] < ex.controller.singular_value_min  # the arm rests past the limit
    assert as_transit.reason is StopReason.SINGULARITY and not as_transit.reached
    assert as_retract.reached, as_retract.reason
    assert float(np.linalg.norm(true_tip(rig) - SING_START)) < 0.003


# -- speed scaling -------------------------------------------------------------------------


def test_control_step_scales_all_joints_by_one_factor() -> None:
    q = solve(np.array([0.66, 0.0, 0.10]))
    T = model().fk_tip(q)
    cfg = ControllerConfig(free_roll=False)  # the 6D step, compared with J^+ below
    v_ref = np.array([0.0, 1.5, 0.5])  # far beyond what the joints can do at this pose
    step = control_step(model(), q, T[:3, 3], v_ref, T[:3, :3], cfg)
    assert step.stop is None
    assert step.speed_scale < 1.0
    twist = np.concatenate([v_ref, np.zeros(3)])
    unscaled, _ = damped_pinv_apply(
        model().tip_jacobian(q), twist, cfg.damping_onset, cfg.damping_max
    )
    limit = model().velocity_limit_rad_s
    assert np.max(np.abs(unscaled) / limit) > 1.0  # the request really exceeds a limit
    moving = np.abs(unscaled) > 1e-9
    ratios = step.qd_rad_s[moving] / unscaled[moving]
    np.testing.assert_allclose(ratios, step.speed_scale, rtol=1e-12)
    assert float(np.max(np.abs(step.qd_rad_s) / limit)) == pytest.approx(1.0, abs=1e-12)
    # A slow request is left alone.
    slow = control_step(model(), q, T[:3, 3], v_ref * 0.01, T[:3, :3], cfg)
    assert slow.speed_scale == 1.0


def test_fast_move_on_the_rig_slows_the_reference_and_keeps_the_line() -> None:
    a = np.array([0.63, -0.12, 0.10])
    b = np.array([0.63, 0.15, 0.10])
    rig, clock = make_rig(EMPTY, None, solve(a))
    mock = mock_of(rig)
    tips: list[np.ndarray] = []
    record_firmware(rig, lambda: tips.append(true_tip(rig)))
    sent: list[np.ndarray] = []
    original_send = mock.send_joint_velocity_point

    def send(qd):  # type: ignore[no-untyped-def]
        sent.append(np.asarray(qd, dtype=float))
        original_send(qd)

    mock.send_joint_velocity_point = send  # type: ignore[method-assign]
    out = run_on(rig, clock, lambda: rig.executor.move_line(b, 0.6, MoveKind.JOG))
    assert out.reached, out.stop
    # Every point streamed to the base is within the joint speed limits (the firmware would
    # clamp that one joint alone and bend the path).
    limit = np.asarray(mock.limits.speed_rad_s)
    worst = max(float(np.max(np.abs(qd) / limit)) for qd in sent)
    assert 0.99 < worst <= 1.0 + 1e-12
    assert out.min_speed_scale < 0.9  # the joints could not follow 0.6 m/s: time stretched
    off_line_m = max(distance_to_line(t, a, b) for t in tips)
    assert off_line_m < 0.002
    # Nor did it have to truncate an acceleration.
    assert mock.truncated_cycles == 0
    assert float(np.linalg.norm(true_tip(rig) - b)) < 0.002


def test_the_ramp_between_the_two_points_of_a_step_never_leaves_the_limits() -> None:
    rig, _clock = make_rig(EMPTY, None, solve(np.array([0.63, 0.0, 0.10])))
    ex = rig.executor
    limit = np.asarray(rig.arm.limits.speed_rad_s)
    # A joint at its limit (within rounding) and not changing: no ramp needed, no NaN.
    qd = limit * (1.0 + 1e-15)
    assert ex._ramp_within_limits(qd, np.zeros(6)) == 1.0
    # Accelerating at the limit: the ramp shrinks so both points stay within it.
    qd = 0.9 * limit
    delta = 0.2 * limit
    f = ex._ramp_within_limits(qd, delta)
    assert 0.0 < f < 1.0
    assert np.all(np.abs(qd + f * delta) <= limit * (1 + 1e-12))
    assert np.all(np.abs(qd - f * delta) <= limit)
    # Well within the limits: the ramp is kept whole.
    assert ex._ramp_within_limits(0.2 * limit, 0.1 * limit) == 1.0


# -- contact stop and retract --------------------------------------------------------------


def _wall_world(x_m: float) -> World:
    return World("wall", (Box((x_m, -1.0, -1.0), (x_m + 0.3, 1.0, 2.0), "wall"),))


def test_contact_stops_on_the_first_sample_over_threshold_and_retract_comes_back() -> None:
    start = np.array([0.63, 0.0, 0.10])
    wall_x = 0.66
    rig, clock = make_rig(_wall_world(wall_x), None, solve(start))
    mock = mock_of(rig)
    seen: list[tuple[int, bool, bool]] = []  # (counter, over threshold, armed) per sample
    at_trip: list[dict[str, object]] = []
    original = rig.monitor.on_sample

    def on_sample(sample):  # type: ignore[no-untyped-def]
        over, _, _ = classify_force(rig.monitor.compensate(sample), rig.monitor.cfg)
        seen.append((sample.counter, over, rig.monitor.armed))
        return original(sample)

    rig.monitor.on_sample = on_sample  # type: ignore[method-assign]

    def trip_snapshot(event):  # type: ignore[no-untyped-def]
        if event.reason is StopReason.CONTACT:
            at_trip.append(
                {
                    "t": clock.now_s(),
                    "pacer_next": rig.pacer.current(clock.now_s()),
                    "queue": list(mock._queue),
                    "tip": true_tip(rig),
                }
            )

    rig.latch.on_trip(trip_snapshot)
    rest: list[np.ndarray] = []

    async def probe_and_retract():  # type: ignore[no-untyped-def]
        ex = rig.executor
        probe = await ex.move_line(start + np.array([0.12, 0.0, 0.0]), 0.1, MoveKind.PROBE)
        rest.append(true_tip(rig))
        rig.latch.reset()
        back = await ex.move_line(start, profile().motion.transit_speed_mps, MoveKind.RETRACT)
        return probe, back

    probe, back = run_on(rig, clock, probe_and_retract)
    assert probe.reason is StopReason.CONTACT and probe.contact is not None
    # The stop came from the first over-threshold sample of the armed move, in its own call.
    first_over = next(c for c, over, armed in seen if over and armed)
    assert probe.contact.counter == first_over
    assert len(at_trip) == 1
    assert at_trip[0]["t"] == pytest.approx(probe.contact.t_s)
    assert at_trip[0]["pacer_next"] == ZERO
    assert at_trip[0]["queue"] == [ZERO]  # the base holds nothing but one zero point
    # Where the contact was: the tip's round end (the stick's radius) at the wall face.
    assert probe.contact_tip_m is not None
    r = profile().tool.stick_radius_m
    assert wall_x - r - 0.001 < float(probe.contact_tip_m[0]) < wall_x
    # Overtravel after the trip is bounded (issue 4: <= 5 mm at 0.1 m/s), true and measured.
    true_overtravel = float(np.linalg.norm(rest[0] - at_trip[0]["tip"]))  # type: ignore[operator]
    assert probe.overtravel_m <= 0.005
    assert true_overtravel <= 0.005
    # Retract: back at the start, nothing pressing, the monitor below threshold.
    assert back.reached, back.stop
    assert float(np.linalg.norm(true_tip(rig) - start)) < 0.002
    assert not rig.monitor.over_threshold
    over, _, _ = classify_force(rig.monitor.last_force_n, rig.monitor.cfg)
    assert not over


# -- pacing --------------------------------------------------------------------------------


def test_exactly_one_point_every_10_ms_two_per_control_step_and_zero_after() -> None:
    a = np.array([0.63, -0.06, 0.10])
    b = np.array([0.63, 0.06, 0.10])
    rig, clock = make_rig(EMPTY, None, solve(a))
    mock = mock_of(rig)
    mock.record = True
    sends: list[tuple[float, tuple[float, ...]]] = []
    queue_after_send: list[int] = []
    commands: list[tuple[float, tuple[float, ...], tuple[float, ...] | None]] = []
    original_send = mock.send_joint_velocity_point

    def send(qd):  # type: ignore[no-untyped-def]
        original_send(qd)
        sends.append((clock.now_s(), tuple(qd)))
        queue_after_send.append(mock.queue_length)

    mock.send_joint_velocity_point = send  # type: ignore[method-assign]
    original_set = rig.pacer.set_command

    def set_command(qd, now_s, then_rad_s=None):  # type: ignore[no-untyped-def]
        commands.append(
            (now_s, tuple(qd), None if then_rad_s is None else tuple(float(v) for v in then_rad_s))
        )
        original_set(qd, now_s, then_rad_s)

    rig.pacer.set_command = set_command  # type: ignore[method-assign]
    marks: dict[str, int] = {}

    async def body():  # type: ignore[no-untyped-def]
        marks["cycle0"] = mock.cycles
        out = await rig.executor.move_line(b, 0.1, MoveKind.JOG)
        marks["cycle1"] = mock.cycles
        marks["sends1"] = len(sends)
        await clock.sleep(0.2)  # nobody commands anything now
        return out

    out = run_on(rig, clock, body)
    assert out.reached
    # One point every 10 ms, exactly, for the whole run (tare, move and after).
    times = np.array([t for t, _ in sends])
    np.testing.assert_allclose(np.diff(times), 0.01, atol=1e-9)
    # The base consumes one per cycle: never an empty queue while moving, never a backlog.
    during = [r for r in mock.history if marks["cycle0"] < r.cycle <= marks["cycle1"]]
    assert during and all(r.commanded_rad_s is not None for r in during)
    assert max(queue_after_send) <= 2
    assert mock.dropped_points == 0
    # Every control step's command reaches the arm as its two points, in order.
    assert len(commands) >= 20
    for t_cmd, first, then in commands:
        after = [qd for t, qd in sends if t_cmd < t <= t_cmd + 0.02 + 1e-9]
        assert len(after) == 2
        assert after[0] == pytest.approx(first, abs=0.0)
        assert after[1] == pytest.approx(then, abs=0.0)
    # After the last command the dead-man sends zeros, and the arm stands still.
    last_cmd_t = commands[-1][0]
    late = [qd for t, qd in sends if t > last_cmd_t + 0.03]
    assert late and all(qd == ZERO for qd in late)
    assert mock.velocities_rad_s == ZERO


def test_when_the_control_loop_dies_mid_move_the_dead_man_stops_the_arm() -> None:
    """The loop task is cancelled in the middle of a move (as if it crashed): nobody zeroes
    the pacer, so the dead-man must: the last command goes out for at most its stale time,
    then a brake from the last point sent (all joints in proportion, no longer than the
    firmware's own stop), then only zeros, and the base comes to rest."""
    a = np.array([0.63, -0.06, 0.10])
    rig, clock = make_rig(EMPTY, None, solve(a))
    mock = mock_of(rig)
    sends: list[tuple[float, tuple[float, ...]]] = []
    original_send = mock.send_joint_velocity_point

    def send(qd):  # type: ignore[no-untyped-def]
        original_send(qd)
        sends.append((clock.now_s(), tuple(qd)))

    mock.send_joint_velocity_point = send  # type: ignore[method-assign]
    died: list[float] = []

    async def body() -> None:
        task = asyncio.ensure_future(
            rig.executor.move_line(a + np.array([0.0, 0.12, 0.0]), 0.1, MoveKind.PROBE)
        )
        await clock.sleep(0.5)
        task.cancel()
        died.append(clock.now_s())
        with pytest.raises(asyncio.CancelledError):
            await task
        await clock.sleep(0.3)

    run_on(rig, clock, body)
    moving = [t for t, qd in sends if t < died[0] and qd != ZERO]
    assert moving, "the move had not started"
    last_nonzero = max(t for t, qd in sends if qd != ZERO)
    stale_after_s = 1.5 * profile().motion.control_period_s  # what the rig gives its pacer
    last_fresh = [qd for t, qd in sends if t <= died[0] + stale_after_s and qd != ZERO][-1]
    brake_s = max(abs(v) / a for v, a in zip(last_fresh, mock.limits.accel_rad_s2, strict=True))
    assert last_nonzero - died[0] <= stale_after_s + brake_s + 2 * mock.limits.cycle_period_s
    assert all(qd == ZERO for t, qd in sends if t > last_nonzero)
    # The brake: every point after the command went stale is the last one scaled down.
    after = [qd for t, qd in sends if t > died[0] + stale_after_s + mock.limits.cycle_period_s]
    scale = [float(np.dot(qd, last_fresh) / np.dot(last_fresh, last_fresh)) for qd in after]
    assert all(b <= a + 1e-9 for a, b in zip(scale, scale[1:], strict=False))
    for qd, k in zip(after, scale, strict=True):
        assert np.allclose(qd, k * np.asarray(last_fresh), atol=1e-9)
    assert mock.velocities_rad_s == ZERO
    assert rig.pacer.stale_count > 0


def test_the_pacer_dead_man_brakes_to_zero_once_the_command_goes_stale() -> None:
    mock = mock_of(make_rig(EMPTY, None, solve(np.array([0.63, 0.0, 0.10])))[0])
    mock.connect()
    mock.start()
    pacer = VelocityPacer(mock, stale_after_s=0.03)
    qd = (0.1, 0.0, 0.0, 0.0, 0.0, 0.0)
    then = (0.2, 0.0, 0.0, 0.0, 0.0, 0.0)
    pacer.set_command(qd, 0.0, then_rad_s=then)
    times = [0.001 + 0.01 * k for k in range(12)]
    sent = [pacer.cycle(t) for t in times]
    assert sent[:3] == [qd, then, then]
    # Stale from 30 ms: never repeated; a brake from the last point sent (0.2 rad/s at
    # 3.49 rad/s^2 is 6 cycles), then zero.
    assert [p[0] for p in sent[3:9]] == pytest.approx([0.2 * k / 6 for k in (5, 4, 3, 2, 1, 0)])
    assert all(p[1:] == (0.0,) * 5 for p in sent)
    assert sent[9:] == [ZERO, ZERO, ZERO]
    assert pacer.sent_count == 12 and pacer.stale_count == 9
    # A halted arm holds only the zero it was given.
    mock.halt()
    assert mock.queue_length == 1


def test_the_pacer_refuses_a_non_finite_command_and_sends_zero() -> None:
    mock = mock_of(make_rig(EMPTY, None, solve(np.array([0.63, 0.0, 0.10])))[0])
    mock.connect()
    mock.start()
    pacer = VelocityPacer(mock, stale_after_s=0.03)
    good = (0.1, 0.0, 0.0, 0.0, 0.0, 0.0)
    pacer.set_command(good, 0.0)
    assert pacer.cycle(0.001) == good
    for bad in ((float("nan"),) + good[1:], good[:5] + (float("inf"),)):
        with pytest.raises(ValueError, match="non-finite"):
            pacer.set_command(good, 0.005, then_rad_s=bad)
        assert pacer.cycle(0.011) == ZERO  # the previous command is not repeated either
    with pytest.raises(ValueError, match="non-finite"):
        pacer.set_command((float("nan"),) * 6, 0.02)
    assert pacer.cycle(0.021) == ZERO


def _singular_stop(controlled: bool) -> tuple[MockArm, list[int], float, float]:
    """Run the jog through the singularity; return the mock, the trip cycle and the tip's
    distance from the line at the trip and at rest."""
    import hapex.runtime.rig as rig_module

    saved = rig_module.CONTROLLED_STOPS
    if not controlled:
        rig_module.CONTROLLED_STOPS = frozenset()
    try:
        rig, clock = make_rig(EMPTY, None, solve(SING_START))
        mock = mock_of(rig)
        mock.record = True
        trip_cycle: list[int] = []
        at_trip: list[np.ndarray] = []

        def note(_e: object) -> None:
            trip_cycle.append(mock.cycles)
            at_trip.append(true_tip(rig))

        rig.latch.on_trip(note)
        out = run_on(rig, clock, lambda: rig.executor.move_line(SING_END, 0.1, MoveKind.JOG))
        assert out.reason is StopReason.SINGULARITY
    finally:
        rig_module.CONTROLLED_STOPS = saved
    a, b = np.asarray(SING_START), np.asarray(SING_END)
    u = (b - a) / np.linalg.norm(b - a)

    def off_line_m(tip: np.ndarray) -> float:
        p = tip - a
        return float(np.linalg.norm(p - np.dot(p, u) * u))

    return mock, trip_cycle, off_line_m(at_trip[0]), off_line_m(true_tip(rig))


def test_a_predicted_stop_brakes_every_joint_together_and_keeps_closer_to_the_line() -> None:
    # A plain zero lets the firmware slow each joint on its own (the fastest joint last), which
    # bends the tool off the path whose stopping point the loop checked. A predicted stop
    # brakes all joints in proportion instead, within the acceleration limits.
    mock, trip_cycle, at_trip_m, at_rest_m = _singular_stop(controlled=True)
    after = [r.commanded_rad_s for r in mock.history if r.cycle > trip_cycle[0]]
    moving = [np.asarray(c) for c in after if c is not None and any(c)]
    assert len(moving) >= 2
    first = moving[0]
    j = int(np.argmax(np.abs(first)))
    for point in moving[1:]:
        assert np.allclose(point, first * (point[j] / first[j]), atol=1e-12)
        assert abs(point[j]) < abs(first[j])
    assert mock.truncated_moving_cycles == 0
    _, _, plain_at_trip_m, plain_at_rest_m = _singular_stop(controlled=False)
    assert plain_at_trip_m == pytest.approx(at_trip_m, abs=1e-6)  # the same run up to the stop
    # Off the line by less than half of what the firmware's own per-joint stop gives.
    assert at_rest_m - at_trip_m < 0.5 * (plain_at_rest_m - plain_at_trip_m)
