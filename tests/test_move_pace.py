"""What a move spends besides its reference (pace, issue 11's time per probe): a transit or
retract ends once the tip is within the executor's end tolerance, a probe with no boundary
still settles on its target. Calibrated mock arm (profile sim), simulated
clock, a few seconds of simulated time each."""

from __future__ import annotations

import numpy as np
from simrig import EMPTY, make_rig, run_on, solve, true_tip

from hapex.runtime.motion import MoveKind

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
