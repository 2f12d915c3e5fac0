"""The Ruckig line reference (pure core) and a blended move on the simulated rig: straight,
within its limits, and no stop between collinear segments."""

from __future__ import annotations

import numpy as np
from simrig import (
    EMPTY,
    distance_to_line,
    make_rig,
    mock_of,
    model,
    record_firmware,
    run_on,
    solve,
    true_tip,
)

from hapex.core.reference import LineReference, PathLimits
from hapex.runtime.motion import Extension, MoveKind

LIMITS = PathLimits(speed_mps=0.1, accel_mps2=0.5, jerk_mps3=4.0)


def _samples(ref: LineReference, dt_s: float = 0.002) -> list[tuple[np.ndarray, ...]]:
    return [ref.sample(t) for t in np.arange(0.0, ref.duration_s + dt_s, dt_s)]


def test_reference_stays_on_the_line_within_its_limits_and_ends_at_rest() -> None:
    a = np.array([0.63, -0.05, 0.10])
    b = np.array([0.70, 0.08, 0.02])  # a diagonal: every axis moves
    ref = LineReference(a, b, LIMITS)
    pts = _samples(ref)
    for p, v, acc in pts:
        assert distance_to_line(p, a, b) < 1e-9
        assert float(np.linalg.norm(v)) <= LIMITS.speed_mps * (1 + 1e-6)
        assert float(np.linalg.norm(acc)) <= LIMITS.accel_mps2 * (1 + 1e-6)
    p_end, v_end, a_end = ref.sample(ref.duration_s)
    np.testing.assert_allclose(p_end, b, atol=1e-9)
    assert float(np.linalg.norm(v_end)) < 1e-9 and float(np.linalg.norm(a_end)) < 1e-9
    # It does reach the speed limit on a 15 cm line (the limits are not just never hit).
    assert max(float(np.linalg.norm(v)) for _p, v, _a in pts) > 0.99 * LIMITS.speed_mps
    # Jerk-limited: the acceleration changes at most jerk * dt between samples.
    accs = np.array([acc for _p, _v, acc in pts])
    assert float(np.max(np.linalg.norm(np.diff(accs, axis=0), axis=1))) <= 4.0 * 0.002 * 1.01


def test_retarget_along_the_line_keeps_velocity_and_does_not_stop() -> None:
    a = np.array([0.63, -0.06, 0.10])
    b = a + np.array([0.0, 0.06, 0.0])
    c = a + np.array([0.0, 0.12, 0.0])
    ref = LineReference(a, b, LIMITS)
    tau = ref.duration_s * 0.6
    p_before, v_before, a_before = ref.sample(tau)
    ref.retarget(tau, c)
    p_after, v_after, a_after = ref.sample(0.0)
    np.testing.assert_allclose(p_after, p_before, atol=1e-12)
    np.testing.assert_allclose(v_after, v_before, atol=1e-9)
    np.testing.assert_allclose(a_after, a_before, atol=1e-9)
    pts = _samples(ref)
    # Passing the old target at speed, straight on to the new one.
    at_b = min(pts, key=lambda s: float(np.linalg.norm(s[0] - b)))
    assert float(np.linalg.norm(at_b[1])) > 0.9 * LIMITS.speed_mps
    for p, _v, _a in pts:
        assert distance_to_line(p, a, c) < 1e-9
    np.testing.assert_allclose(ref.sample(ref.duration_s)[0], c, atol=1e-9)


def test_blended_move_on_the_rig_passes_the_first_target_without_stopping() -> None:
    a = np.array([0.63, -0.06, 0.10])
    b = a + np.array([0.0, 0.06, 0.0])
    c = a + np.array([0.0, 0.12, 0.0])
    rig, clock = make_rig(EMPTY, None, solve(a))
    mock = mock_of(rig)
    track: list[tuple[np.ndarray, float]] = []
    dt = mock.limits.cycle_period_s
    last: list[np.ndarray] = []

    def sample() -> None:
        tip = true_tip(rig)
        if last:
            track.append((tip, float(np.linalg.norm(tip - last[0])) / dt))
            last[0] = tip
        else:
            last.append(tip)

    record_firmware(rig, sample)
    extended: list[np.ndarray] = []
    passed: list[np.ndarray] = []

    def extend(current_target: np.ndarray) -> Extension | None:
        if extended:
            return None
        extended.append(current_target.copy())
        return Extension(c, frozenset())

    out = run_on(
        rig,
        clock,
        lambda: rig.executor.move_line(
            b, 0.1, MoveKind.PROBE, extend=extend, on_passed=passed.append
        ),
    )
    assert out.reached
    np.testing.assert_allclose(out.target_m, c)
    assert len(passed) == 1 and np.allclose(passed[0], b)
    np.testing.assert_allclose(true_tip(rig), c, atol=0.002)
    # No stop at b: where the tip passes within 5 mm of b it still moves at most of the speed.
    near_b = [v for p, v in track if float(np.linalg.norm(p - b)) < 0.005]
    assert near_b and min(near_b) > 0.07
    assert max(distance_to_line(p, a, c) for p, _v in track) < 0.002
    assert model() is rig.model
