"""A retract refused on the way back tries the other safe ways out before the run stops
(hapex.runtime.retract_again): the line again from where it stopped, then the joint path back
to where the move started."""

from __future__ import annotations

import pytest
from obstacle_family import drawn_world, measure

import hapex.runtime.retract_again as retract_again


def _refusals_of_the_way_back(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """What each retract refused on the way did, as its refusal line says."""
    said: list[str] = []
    orig = retract_again.retract_again

    async def recorded(ex, out, to_m, leaving):  # type: ignore[no-untyped-def]
        n = len(ex.result.refusals)
        back = await orig(ex, out, to_m, leaving)
        said.extend(ex.result.refusals[n:] or ["not got back"])
        return back

    monkeypatch.setattr(retract_again, "retract_again", recorded)
    return said


def test_table_seed_6_runs_to_the_end() -> None:
    """Table family seed 6: the probe of (1, 2, 2) from (2, 2, 2) met the table's top; the
    stick had passed within a millimetre of occupied (1, 2, 1) on the way in, and 1 cm back on
    the way out (0.3 mm lower) the retract was refused on it: the run stopped, exit 4 ("retract
    did not get back: tool_stick with cell (1, 2, 1)"). Whether this run's path still meets
    that refusal depends on every motion rule before it (with probes slowed near unknown space
    it does not); the ways out themselves are tested below, on a refusal made on purpose. The
    run classifies every learnable cell, nothing against the truth, no arm contact."""
    r = measure(drawn_world("table", 6))
    assert r["missed_learnable"] == []
    assert r["against_truth"] == []
    assert r["arm_contacts"] == 0


def _stopped_in_a_cell(line_tries: int | None, monkeypatch: pytest.MonkeyPatch):  # type: ignore[no-untyped-def]
    """A retract stopped by a collision prediction with the stick 0.5 mm inside the occupied
    cell (1, 0, 0) (the stop's overtravel carried it there), heading back to the centre of
    the free cell (0, 0, 0) it came from; every other cell free, the world empty (nothing to
    meet). ``retract_again`` from there: (what it returned, the refusal lines, the true tip,
    where it headed)."""
    import numpy as np

    from hapex.core.control import StopReason
    from hapex.core.grid import CellState, GridSpec
    from hapex.core.map import ExplorationMap
    from hapex.core.planners import make_planner
    from hapex.core.reach import compute_reach
    from hapex.runtime.explorer import Explorer
    from hapex.runtime.motion import MoveKind, MoveOutcome
    from tests.simrig import make_rig, model, profile, ready_q, solve, true_tip

    if line_tries is not None:
        monkeypatch.setattr(retract_again, "LINE_TRIES", line_tries)
    s = profile().grid.cell_size_m
    g = GridSpec.placed((3, 2, 1), s, 0.60, -0.10, center_y_m=0.0)
    cells = ExplorationMap(g)
    for i in g.indices():
        cells.classify(i, CellState.OCCUPIED if i == (1, 0, 0) else CellState.FREE)
    to = np.asarray(g.center_m((0, 0, 0)))
    lo, _hi = g.cell_bounds_m((1, 0, 0))
    p = to.copy()
    p[1] = lo[1] + 0.0005  # the tip's centre 0.5 mm into the occupied cell
    rig, clock = make_rig(grid_spec=g, q0=solve(p))
    ex = Explorer(
        rig, g, make_planner("sweep", g, 0), compute_reach(model(), g, ready_q()), cells=cells
    )
    ex._line_q0 = solve(to)  # the retract heads for where the line move started

    async def body():  # type: ignore[no-untyped-def]
        async with rig:
            ex._apply_resumed_scene()
            assert (1, 0, 0) in ex._stick_cells_now()
            here = rig.executor.tip_m()
            rig.latch.trip(
                StopReason.COLLISION_PREDICTED, rig.clock.now_s(), "tool_stick with cell (1, 0, 0)"
            )
            out = MoveOutcome(MoveKind.RETRACT, False, here, here, to)
            back = await retract_again.retract_again(ex, out, to, frozenset({(0, 0, 0)}))
            return back, true_tip(rig)

    back, tip = clock.run(body())
    return back, list(ex.result.refusals), tip, to


def test_the_line_again_opens_the_cell_the_stop_carried_the_stick_into(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import numpy as np

    back, said, tip, to = _stopped_in_a_cell(None, monkeypatch)
    assert back.reached, said
    assert any("on again from where it stopped" in s and "(1, 0, 0)" in s for s in said), said
    assert float(np.linalg.norm(tip - to)) < 0.003


def test_without_the_line_again_the_joint_path_back_gets_out_of_the_cell(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import numpy as np

    back, said, tip, to = _stopped_in_a_cell(0, monkeypatch)
    assert back.reached, said
    assert any("back by the joint path" in s for s in said), said
    assert float(np.linalg.norm(tip - to)) < 0.003
