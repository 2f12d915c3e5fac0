"""A stick touch during a joint move (hapex.runtime.joint_touch, hapex.core.joint_touch_place):
placed only where one cell alone can hold it, recorded either way, the arm backed out the way
it came; and the tool's turn in place keeps its tip out of the grid (hapex.runtime.probe_turn).
"""

from __future__ import annotations

import numpy as np

from hapex.core.grid import CellState, GridSpec
from hapex.core.joint_touch_place import Stick, place_joint_touch
from hapex.core.map import ExplorationMap
from hapex.core.planners import make_planner
from hapex.core.planners.base import Step, straightest_path
from hapex.core.reach import compute_reach
from hapex.core.world import Box, World
from hapex.runtime.explorer import Explorer
from tests.simrig import grid, make_rig, model, profile, ready_q, true_tip

# -- where a touch is (pure) ----------------------------------------------------------------------

G = GridSpec((3, 3, 3), 0.06, (0.6, -0.09, 0.0))  # x 0.60-0.78, y -0.09-0.09, z 0-0.18


def _stick(a: tuple[float, float, float], b: tuple[float, float, float]) -> Stick:
    return Stick(np.array(a), np.array(b), 0.006)


def test_a_tip_first_touch_inside_one_cell_is_placed_at_the_tip() -> None:
    """The stick pushed 1 cm along its own axis, its tip ending in (1, 1, 1): only the tip
    entered space it had not filled while free."""
    u = np.array([1.0, 0.0, 0.0])
    b0 = np.array([0.69, 0.0, 0.09])  # the centre of (1, 1, 1)
    free = [
        _stick(tuple(b0 - 0.3 * u + k * 0.001 * u), tuple(b0 + k * 0.001 * u)) for k in range(8)
    ]
    at = _stick(tuple(b0 - 0.3 * u + 0.01 * u), tuple(b0 + 0.01 * u))
    got = place_joint_touch(G, at, free)
    assert got.cell == (1, 1, 1) and got.part == "tip", got.detail


def test_a_touch_by_the_body_inside_one_cell_is_placed_on_the_body() -> None:
    """A stick whose whole length lies in (1, 1, 1), moved 4 mm sideways: the new space is a
    slab along its body, all in that cell."""
    free = [_stick((0.675, y, 0.09), (0.705, y, 0.09)) for y in np.arange(-0.004, 0.0, 0.001)]
    got = place_joint_touch(G, _stick((0.675, 0.0, 0.09), (0.705, 0.0, 0.09)), free)
    assert got.cell == (1, 1, 1) and got.part == "body", got.detail


def test_a_touch_whose_new_space_spans_two_cells_or_leaves_the_grid_is_not_placed() -> None:
    # Across the boundary between (1, 1, 1) and (1, 1, 2) at x = 0.72.
    free = [_stick((0.69, y, 0.09), (0.75, y, 0.09)) for y in np.arange(-0.004, 0.0, 0.001)]
    got = place_joint_touch(G, _stick((0.69, 0.0, 0.09), (0.75, 0.0, 0.09)), free)
    assert got.cell is None and got.cells == ((1, 1, 1), (1, 1, 2)) and not got.outside_grid
    assert "cannot be placed" in got.detail
    # Its body out of the grid (in front of it), as a stick trails in front of the near face.
    free = [_stick((0.40, y, 0.09), (0.63, y, 0.09)) for y in np.arange(-0.004, 0.0, 0.001)]
    got = place_joint_touch(G, _stick((0.40, 0.0, 0.09), (0.63, 0.0, 0.09)), free)
    assert got.cell is None and got.outside_grid and got.cells == ((1, 1, 0),)
    # Never free while it moved (a force from the start): the whole stick is new space.
    got = place_joint_touch(G, _stick((0.675, 0.0, 0.09), (0.705, 0.0, 0.09)), [])
    assert got.cell == (1, 1, 1) and got.part == "body"


# -- on the simulated rig ----------------------------------------------------------------------


def _free_explorer(world: World, g: GridSpec) -> tuple[Explorer, object, object]:
    cells = ExplorationMap(g)
    for i in g.indices():
        cells.classify(i, CellState.FREE)  # as probes through the cells' centres leave them
    rig, clock = make_rig(world, g)
    ex = Explorer(
        rig, g, make_planner("sweep", g, 0), compute_reach(model(), g, ready_q()), cells=cells
    )
    ex.probe_rule = None
    return ex, rig, clock


def _cube_run(place: object = None):  # type: ignore[no-untyped-def]
    """A joint move pushing the stick 2.5 cm along its axis from the centre of the free cell
    (1, 1, 1) into a 6 mm cube 2 cm ahead of the tip, inside that cell (a box the cell's
    probe lines missed); ``place`` stands in for the placement rule when given."""
    import hapex.runtime.joint_touch as jt

    s = profile().grid.cell_size_m
    g = GridSpec.placed((3, 3, 3), s, 0.60, -0.10, center_y_m=0.0)
    c = np.asarray(g.center_m((1, 1, 1)))
    axis = model().exploring_rotation()[:, 2]
    hit = c + 0.029 * axis  # the cube's centre: its near face about 2 cm ahead of the tip
    box = Box(tuple(hit - 0.003), tuple(hit + 0.003), "cube")
    assert g.index_of(tuple(hit)) == (1, 1, 1)
    ex, rig, clock = _free_explorer(World("cube", (box,)), g)
    journal: list[object] = []
    ex.journal = journal.append

    async def body():  # type: ignore[no-untyped-def]
        async with rig:  # type: ignore[attr-defined]
            ex._apply_resumed_scene()
            assert await ex._enter() and ex.current is not None
            if ex.current != (1, 1, 1):
                path = straightest_path(ex.map, ex.current, (1, 1, 1))
                assert await ex._transit_to(Step((1, 1, 1), path))
            q0 = rig.executor.measured_q()  # type: ignore[attr-defined]
            q1 = rig.model.ik_tip(c + 0.025 * axis, q0).q  # type: ignore[attr-defined]
            out = await ex._joint_move(q1)
            return out, q0, rig.executor.measured_q()  # type: ignore[attr-defined]

    real = jt.place_joint_touch
    if place is not None:
        jt.place_joint_touch = lambda *_a, **_k: place  # type: ignore[assignment]
    try:
        out, q0, q_after = clock.run(body())  # type: ignore[attr-defined]
    finally:
        jt.place_joint_touch = real
    return ex, rig, g, journal, out, q0, q_after


def test_a_joint_move_touch_that_no_cell_alone_can_hold_is_recorded_and_backed_out() -> None:
    """Before hapex.runtime.joint_touch the move stopped on the cube and nothing backed out:
    the stick stayed pressed on it (the monitor over its threshold) and every later joint move
    stopped on that force at once (box family seed 7, BENCHMARKS.md 6b). Now the touch is
    recorded and the arm is back where the move started, the force off. It is not placed: a
    joint move's straight joint path is not a straight line of the stick, and over the 50 ms
    before the reading the body swept 1.5 mm sideways along its whole length, out of the grid
    (a touch there is as possible as one at the tip)."""
    ex, rig, _g, journal, out, q0, q_after = _cube_run()
    assert out.contact is not None and not out.reached
    assert ex.map.is_free((1, 1, 1)) and not ex.map.corrections() and not journal
    assert ex.result.contacts == 1 and len(ex.result.contact_records) == 1
    assert any("not placed" in r and "outside the grid" in r for r in ex.result.refusals)
    np.testing.assert_allclose(q_after, q0, atol=0.01)
    assert not rig.monitor.over_threshold  # type: ignore[attr-defined]


def test_a_placed_joint_move_touch_corrects_its_cell_and_the_arm_leaves_it() -> None:
    """Where the rule places the touch (here given: in (1, 1, 1), at the tip), the cell is
    corrected as a transit's touch corrects it (map, journal, scene), and the arm, backed out
    to the move's start at the cell's centre, goes on out of it into a free neighbour."""
    from hapex.core.joint_touch_place import JointTouchPlace

    given = JointTouchPlace((1, 1, 1), "tip", "given", ((1, 1, 1),))
    ex, rig, g, journal, out, _q0, _q = _cube_run(given)
    assert out.contact is not None and not out.reached
    assert ex.map.state((1, 1, 1)) is CellState.OCCUPIED
    corr = ex.map.correction((1, 1, 1))
    assert corr is not None and "tip touched it during a joint move" in corr.why
    assert journal and getattr(journal[-1], "was", None) is CellState.FREE
    assert any("placed in (1, 1, 1)" in r for r in ex.result.refusals)
    here = g.index_of(tuple(true_tip(rig)))  # type: ignore[arg-type]
    assert here is not None and here != (1, 1, 1) and ex.map.is_free(here) and ex.current == here
    assert not rig.monitor.over_threshold  # type: ignore[attr-defined]


def test_the_turn_in_place_keeps_its_tip_out_of_the_grid_when_the_cells_are_free() -> None:
    """From 30 down, 30 left to 35 down, 60 right in front of the 6x6x4 near face's middle
    with every cell known free: merged into the fewest joint moves that pass the whole-path
    check, the turn's poses swung the tip into the grid (into cells known free, where a box
    filling a sliver met it on box family seed 7); with the grid kept out, every joint move of
    the turn keeps the tip's sphere out of it, and the turn still ends at the new direction."""
    from hapex.runtime.probe_directions import direction_deg
    from hapex.runtime.probe_turn import _grid_box, joint_legs, tip_enters, turn_poses
    from tests.probe_helpers import probe_passes

    shape = (6, 6, 4)
    g = grid(shape)
    rig, _clock = make_rig(grid_spec=g)
    assert rig.scene is not None
    rig.scene.sync_free(set(g.indices()))
    by_dir = {direction_deg(p.model): p for p in probe_passes(shape)}
    old, new = by_dir[(30.0, 30.0)], by_dir[(35.0, -60.0)]
    mid = (2, 2, 0)
    front = np.asarray(g.center_m(mid)) - np.array([g.cell_size_m, 0.0, 0.0])
    q_old = old.model.ik_tip(front, old.reach.q_of(mid)).q
    poses = turn_poses(old.model, front, q_old, new.model)
    assert poses is not None
    box, r = _grid_box(g), profile().tool.stick_radius_m

    def entered(legs: list[np.ndarray]) -> list[np.ndarray]:
        q, out = q_old, []
        for leg in legs:
            t = tip_enters(new.model, q, leg, box, r)
            if t is not None:
                out.append(t)
            q = leg
        return out

    merged, _why = joint_legs(new.model, rig.scene, q_old, poses)
    assert entered(merged)  # the old way: the tip swings into the free cells
    legs, why = joint_legs(new.model, rig.scene, q_old, poses, (box, r))
    assert legs and not entered(legs), why
    assert np.linalg.norm(new.model.fk_tip(legs[-1])[:3, 3] - front) < 1e-3


def test_box_family_seed_7_answers_every_request(tmp_path: object) -> None:
    """Box family seed 7 (6x6x4): a box 0.127 m tall stands in the near layer in front of the
    near face's middle, where the tool turns between directions. On main fe02256 (the sixth
    session's code) the top at (0.7748, -0.1417) and the floor at (0.7396, 0.05) were answered
    `no_safe_approach` after 15 directions: a turn's joint move swung the tip 4 cm into the
    free cell (2, 2, 0), met the box's corner 1.3 cm into it, and the stick stayed pressed on
    it at 7.5 N while every later joint move stopped at once. Now all four are right and the
    arm never touches the world."""
    from pathlib import Path

    from rich.console import Console

    from hapex.api import probe
    from hapex.cli.bench_probe import check
    from hapex.sim.box_worlds import box_world, world_toml

    g = grid((6, 6, 4))
    world, requests = box_world(g, 7)
    path = Path(str(tmp_path)) / "world-7.toml"
    path.write_text(world_toml(world))
    run = probe(
        [r.at_m for r in requests], grid="6x6x4", world=str(path), fast=True,
        out=Path(str(tmp_path)) / "run", record=False, console=Console(quiet=True),
    )  # fmt: skip
    wrong = [
        (r.at_m, r.top_m, a["elevation_m"], a["reason"])
        for r, a in zip(requests, run.answers, strict=True)
        if not check(a, r.top_m, 0.01)
    ]
    assert wrong == []
    assert run.summary["arm_world_contacts"] == 0
