"""What a move spends besides its reference (pace, issue 11's time per probe): a transit or
retract ends once the tip is within the executor's end tolerance, a probe still settles on its
target; a joint move runs at its shares of what a command reaches on this arm and never
streams a point past the firmware's speed limit. Calibrated mock arm (profile sim), simulated
clock, a few seconds of simulated time each."""

from __future__ import annotations

import numpy as np
from simrig import EMPTY, make_rig, mock_of, record_firmware, run_on, solve, true_tip

from hapex.runtime.motion import MoveKind, move_joints
from hapex.runtime.motion.joints import joint_move_limits

A = np.array([0.69, -0.03, 0.14])
B = np.array([0.69, 0.03, 0.14])  # one 6 cm cell sideways, in the grid's middle


def _line(kind: MoveKind) -> tuple[float, float, float]:
    """Duration, measured end error and true end error of the move A -> B of this kind."""
    rig, clock = make_rig(EMPTY, None, solve(A))
    out = run_on(rig, clock, lambda: rig.executor.move_line(B, 0.2, kind))
    assert out.reached, out.stop
    return out.duration_s, out.final_error_m, float(np.linalg.norm(true_tip(rig) - B))


def test_a_transit_ends_within_its_tolerance_without_the_probe_s_fine_settle() -> None:
    t_transit, err_transit, true_transit = _line(MoveKind.TRANSIT)
    t_probe, _, true_probe = _line(MoveKind.PROBE)
    # The probe settles (0.1 mm, up to 0.1 s) once its reference is at rest; the transit
    # does not, on the same line and reference.
    assert t_probe - t_transit >= 0.06
    assert err_transit <= 0.001
    assert true_transit <= 0.002  # the true tip too (encoder counts are about 1 mm there)
    assert true_probe <= 0.001


def test_joint_moves_use_the_reachable_limits_and_stream_nothing_past_the_firmware() -> None:
    q0 = solve(A)
    q1 = q0 + np.radians([50.0, -15.0, 20.0, 60.0, -40.0, 70.0])
    rig, clock = make_rig(EMPTY, None, q0)
    ex = rig.executor
    assert ex.velocity_observer is not None
    ratio = np.minimum(np.asarray(ex.velocity_observer.ratio), 1.0)
    v_ref, a_ref, clip = joint_move_limits(ex, None)
    v_lim = np.asarray(ex.arm.limits.speed_rad_s)
    np.testing.assert_allclose(v_ref, v_lim * ratio * ex.joint_move_speed_share)
    np.testing.assert_allclose(
        a_ref, np.asarray(ex.arm.limits.accel_rad_s2) * ratio * ex.joint_move_accel_share
    )
    np.testing.assert_allclose(clip, v_lim * ratio)
    mock = mock_of(rig)
    sent: list[np.ndarray] = []
    original_send = mock.send_joint_velocity_point

    def send(qd):  # type: ignore[no-untyped-def]
        sent.append(np.asarray(qd, dtype=float))
        original_send(qd)

    mock.send_joint_velocity_point = send  # type: ignore[method-assign]
    cycles: list[int] = []
    record_firmware(rig, lambda: cycles.append(1))
    out = run_on(rig, clock, lambda: move_joints(ex, q1))
    assert out.reached, out.stop
    assert mock.truncated_cycles <= 2  # the firmware barely had to cut an acceleration
    assert max(float(np.max(np.abs(qd) / v_lim)) for qd in sent) <= 1.0 + 1e-12
    fast_s = out.duration_s
    # The same move at half the firmware's speed limits (a caller's own fraction) is slower.
    rig2, clock2 = make_rig(EMPTY, None, q0)
    slow = run_on(rig2, clock2, lambda: move_joints(rig2.executor, q1, speed_fraction=0.5))
    assert slow.reached, slow.stop
    assert fast_s < 0.85 * slow.duration_s
