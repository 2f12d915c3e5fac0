"""A stick touch during a transit is a touch, not the end of the run (hapex.runtime.transit_touch):
the corrected cell in the map, the journal and the map file; and on the simulated rig, a box
filling a sliver of a cell the map holds free (off the cell's probe lines) that a transit's
shortcut across the cells' corners meets."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hapex import mapio
from hapex.core.grid import CellState, GridSpec
from hapex.core.map import ExplorationMap, MapConflict
from hapex.core.planners import make_planner
from hapex.core.planners.base import Step, straightest_path
from hapex.core.reach import compute_reach
from hapex.core.world import Box, World
from hapex.runtime.explorer import Explorer
from tests.simrig import make_rig, model, profile, ready_q, true_tip

# -- the map's correction -----------------------------------------------------------------------


def test_a_free_cell_touched_later_is_corrected_visibly_and_replays(tmp_path: Path) -> None:
    g = GridSpec((2, 1, 1), 0.06, (0.6, 0.0, 0.0))
    m = ExplorationMap(g)
    m.classify((0, 0, 0), CellState.FREE)
    with pytest.raises(MapConflict):
        m.correct((1, 0, 0), "unknown: nothing to correct")
    with pytest.raises(MapConflict):
        m.classify((0, 0, 0), CellState.OCCUPIED)  # a plain classification never flips it
    change = m.correct((0, 0, 0), "touched in a transit")
    assert change is not None and change.was is CellState.FREE and change.is_correction
    assert m.state((0, 0, 0)) is CellState.OCCUPIED
    assert m.counts()[CellState.FREE] == 0 and m.counts()[CellState.OCCUPIED] == 1
    assert m.correct((0, 0, 0), "again") is None
    assert m.classify((0, 0, 0), CellState.FREE) is None  # the superseded state replays
    assert [c.index for c in m.corrections()] == [(0, 0, 0)]
    assert [c.state for c in m.history()] == [CellState.FREE, CellState.OCCUPIED]
    # The journal and the map file say what the cell was and why it changed.
    with mapio.Journal(tmp_path / "j.jsonl", g) as j:
        j.extend(m.history())
    _, changes = mapio.read_journal(tmp_path / "j.jsonl", g)
    assert changes[-1].was is CellState.FREE and changes[-1].why == "touched in a transit"
    mapio.save_map(m, tmp_path / "map.json")
    assert '"was": "free"' in (tmp_path / "map.json").read_text()
    back = mapio.resume_from(g, tmp_path / "map.json", tmp_path / "j.jsonl")
    assert back.state((0, 0, 0)) is CellState.OCCUPIED
    corr = back.correction((0, 0, 0))
    assert corr is not None and corr.why == "touched in a transit"
    assert mapio.resume_from(g, None, tmp_path / "j.jsonl").state((0, 0, 0)) is CellState.OCCUPIED


# -- on the simulated rig -------------------------------------------------------------------------


def _sliver_world(g: GridSpec) -> tuple[World, Box]:
    """A box filling the far 1.2 cm (+y) of cell (0, 0, 0), its whole height and depth (box
    family seeds 3 and 4 have such): a probe of the cell from above or from the front ends at
    its centre 1.8 cm from the box and classifies it free; a transit from there along the
    grid's width meets it."""
    lo, hi = g.cell_bounds_m((0, 0, 0))
    box = Box((lo[0], hi[1] - 0.012, lo[2]), (hi[0], hi[1], hi[2]), "sliver")
    return World("sliver", (box,)), box


def test_a_transit_meeting_a_sliver_of_a_free_cell_corrects_it_and_goes_on() -> None:
    """On main the transit raised ExploreAborted (`contact during transit`): the run ended."""
    s = profile().grid.cell_size_m
    g = GridSpec.placed((3, 2, 1), s, 0.60, -0.10, center_y_m=0.0)
    world, box = _sliver_world(g)
    # The probe lines ending at (0, 0, 0)'s centre keep the tip's sphere clear of the box.
    c = np.asarray(g.center_m((0, 0, 0)))
    assert box.min_m[1] - c[1] > profile().tool.stick_radius_m + 0.005
    cells = ExplorationMap(g)
    for i in g.indices():
        cells.classify(i, CellState.FREE)  # as the probes left them: every cell free
    journal: list[object] = []
    rig, clock = make_rig(world, g)
    ex = Explorer(
        rig, g, make_planner("sweep", g, 0), compute_reach(model(), g, ready_q()), cells=cells,
        journal=journal.append,
    )  # fmt: skip
    ex.probe_rule = None

    async def body() -> tuple[bool, bool, np.ndarray]:
        async with rig:
            ex._apply_resumed_scene()
            assert await ex._enter() and ex.current is not None
            if ex.current != (0, 0, 0):  # entered above it: down the free column
                assert await ex._transit_to(Step((0, 0, 0), (ex.current, (0, 0, 0))))
            first = await ex._transit_to(Step((2, 0, 0), ((0, 0, 0), (1, 0, 0), (2, 0, 0))))
            back_tip = true_tip(rig)
            # Re-planned with the corrected map, from the free cell it backed out into.
            assert ex.current is not None
            path = straightest_path(cells, ex.current, (2, 0, 0))
            again = await ex._transit_to(Step((2, 0, 0), path))
            return first, again, back_tip

    first, again, back_tip = clock.run(body())
    assert first is False  # the touch ended that transit, not the run
    assert cells.state((0, 0, 0)) is CellState.OCCUPIED
    corr = cells.correction((0, 0, 0))
    assert corr is not None and "transit" in corr.why
    assert journal and getattr(journal[-1], "was", None) is CellState.FREE
    assert ex.result.contacts == 1 and len(ex.result.contact_records) == 1
    assert ex.result.contact_records[0].cell == (0, 0, 0)
    assert ex.transit_touches and abs(ex.transit_touches[0][1] - (box.min_m[1] - 0.006)) < 0.004
    # Backed out the way it came to the transit's start, then (the start cell now occupied)
    # out of it into a free neighbour, away from the touch.
    here = g.index_of(tuple(back_tip))  # type: ignore[arg-type]
    assert here is not None and cells.is_free(here) and here != (1, 0, 0)
    np.testing.assert_allclose(back_tip, g.center_m(here), atol=0.003)
    assert again is True and ex.current == (2, 0, 0)
    assert not rig.monitor.over_threshold
    assert rig.sim is not None
    from hapex.sim.audit import arm_world_contacts

    assert arm_world_contacts(model(), (p.q_rad for p in rig.executor.trajectory), world) == []


def test_a_probe_whose_move_onto_the_line_meets_a_sliver_of_its_start_cell_still_answers() -> None:
    """Box family seed 3's request on a box whose front fills the back 1.7 cm of the column's
    cells (free in the map: their probes pass the centres): the move from the start cell's
    centre onto the descent's line meets the box. On main the answer was `no_safe_approach`
    (`could not bring the tip back onto the line`), the touch neither recorded nor in the map;
    now the cell is corrected, the next level up is the start, and the descent touches the
    top."""
    from hapex.core.descent import ProbeReason
    from hapex.runtime.prober import Prober

    s = profile().grid.cell_size_m
    g = GridSpec.placed((3, 3, 2), s, 0.60, -0.10, center_y_m=0.0)
    top_m = -0.10 + 0.045
    box = Box((0.643, -0.025, -0.40), (0.70, 0.025, top_m), "front sliver")
    world = World("front sliver", (box,))
    cells = ExplorationMap(g)
    for i in g.indices():  # as probes through the cells' centres leave them
        lo, hi = g.cell_bounds_m(i)
        c = g.center_m(i)
        on_line = box.min_m[0] <= c[0] <= box.max_m[0] and box.min_m[1] <= c[1] <= box.max_m[1]
        cells.classify(i, CellState.OCCUPIED if on_line and lo[2] < top_m else CellState.FREE)
    assert cells.is_free((1, 0, 0)) and cells.state((1, 0, 1)) is CellState.OCCUPIED
    rig, clock = make_rig(world, g)
    pr = Prober(rig, g, None, compute_reach(model(), g, ready_q()), cells=cells)

    async def body():  # type: ignore[no-untyped-def]
        async with rig:
            pr._apply_resumed_scene()
            return await pr.answer((0.655, 0.0), 0)

    ans = clock.run(body())
    assert ans.reason is ProbeReason.CONTACT, (ans.reason, ans.detail)
    assert ans.elevation_m is not None and abs(ans.elevation_m - top_m) < 0.01
    assert [c.index for c in cells.corrections()] == [(1, 0, 0)]
    assert [c.kind for c in pr.contact_points] == ["transit", "descent"]


def test_a_hard_touch_that_pushed_the_tip_aside_backs_out_through_the_contacts_point() -> None:
    """A transit at full speed meets a post in a cell held free, head on at the tip's side: the
    stop (2 cm at 0.2 m/s) presses past the sensor's range and pushes the tip about 3 mm off
    its line. Straight back to the transit's start from there drags the stick across the post
    (an unaligned wall's corner on the real clock: still overloaded past the unloading
    travel, the run stopped); first back to where the contact was detected, then on."""
    s = profile().grid.cell_size_m
    g = GridSpec.placed((3, 2, 1), s, 0.60, -0.10, center_y_m=0.0)
    c = np.asarray(g.center_m((1, 0, 0)))
    post = Box((c[0] - 0.015, c[1] + 0.012, -0.40), (c[0] + 0.015, c[1] + 0.03, c[2]), "post")
    world = World("post", (post,))
    cells = ExplorationMap(g)
    for i in g.indices():
        cells.classify(i, CellState.FREE)  # the probes passed 6 mm from the post
    rig, clock = make_rig(world, g)
    ex = Explorer(
        rig, g, make_planner("sweep", g, 0), compute_reach(model(), g, ready_q()), cells=cells
    )
    ex.probe_rule = None
    seen: dict[str, object] = {}

    async def body() -> None:
        async with rig:
            ex._apply_resumed_scene()
            assert await ex._enter() and ex.current is not None
            if ex.current != (0, 0, 0):
                assert await ex._transit_to(
                    Step((0, 0, 0), straightest_path(cells, ex.current, (0, 0, 0)))
                )
            n0 = len(rig.executor.trajectory)
            seen["first"] = await ex._transit_to(Step((2, 0, 0), ((0, 0, 0), (1, 0, 0), (2, 0, 0))))
            seen["path"] = [np.asarray(p.tip_m) for p in rig.executor.trajectory[n0:]]

    clock.run(body())
    assert seen["first"] is False and cells.state((1, 0, 0)) is CellState.OCCUPIED
    touch = np.asarray(ex.transit_touches[0])
    path: list[np.ndarray] = seen["path"]  # type: ignore[assignment]
    stop = int(np.argmax([p[1] for p in path]))  # where the stop ended, farthest along +y
    back = path[stop + 1 :]
    assert min(float(np.linalg.norm(p - touch)) for p in back) < 0.001
    notes = [r for r in ex.result.refusals if r.startswith("retract via the contact's point")]
    assert notes, ex.result.refusals[-5:]
    assert not rig.monitor.over_threshold


def test_a_corrected_near_layer_cell_with_no_free_neighbour_is_left_to_the_front() -> None:
    """The tip rests in a nearest-layer cell just corrected to occupied, and no face neighbour
    is held free (box family seed 3 asked alone: a box fills the back of a top cell the
    request's descent came in by). Before: 'no checked line leads out of it into a free cell',
    the run stopped. The space in front of the grid is known free: it leaves that way."""
    from hapex.runtime.transit_touch import correct, out_of_cell

    s = profile().grid.cell_size_m
    g = GridSpec.placed((3, 2, 2), s, 0.60, -0.10, center_y_m=0.0)
    cells = ExplorationMap(g)
    rig, clock = make_rig(World("empty", ()), g)
    ex = Explorer(
        rig, g, make_planner("sweep", g, 0), compute_reach(model(), g, ready_q()), cells=cells
    )
    ex.probe_rule = None

    async def body() -> None:
        async with rig:
            ex._apply_resumed_scene()
            assert await ex._enter() and ex.current is not None
            cell = ex.current
            assert cell[2] == 0 and cells.is_free(cell)
            assert not any(cells.is_free(n) for n in g.neighbours6(cell))
            correct(ex, cell, "touched in a test", "a test")
            await out_of_cell(ex, cell, ex.center(cell) + np.array([0.01, 0.0, 0.0]))
            assert ex.current is None
            np.testing.assert_allclose(true_tip(rig), ex.front_point(cell), atol=0.003)

    clock.run(body())
