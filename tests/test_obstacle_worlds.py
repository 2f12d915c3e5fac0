"""Small obstacle worlds of the kinds issue 10 names, explored with every candidate direction of
the profile on the SimClock, against the ground-truth oracle (the same directions).

Each world runs the whole rig (about 20-50 s of CPU each), so the suite keeps the three whose
cells need what plain direction groups cannot do: ``table`` (a launch under the table top that is
an island at its probe's direction: reached at another direction, the tool turned inside the
grid, and out again the same way), ``clutter`` (a launch with no path at its direction from
where the tip is: out and in again through another near-face cell) and ``wall-gap`` (the top
row behind the wall: probed from above the grid, the rest of that row from those cells). The
other kinds (overhang, pillars) are measured with the same functions for BENCHMARKS 3a.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import pytest
from simrig import model, profile
from test_directions import (
    _assert_complete,
    _box,
    direction_pass,
    direction_pass_or_none,
    explore_by_direction,
)

from hapex.core.grid import CellState, GridSpec, Index
from hapex.core.oracle import learnable
from hapex.core.probe_options import ProbeRule
from hapex.core.world import Box, World
from hapex.runtime.direction_setup import probe_rule
from hapex.sim.audit import arm_world_contacts


def world_grid() -> GridSpec:
    """4 wide, 3 high, 3 deep, from 0.66 m ahead and 4 cm below the base."""
    return GridSpec.placed((4, 3, 3), 0.06, 0.66, -0.04)


def _post(g: GridSpec, cell: Index, up_to_h: int, side_m: float = 0.03) -> Box:
    """A thin post (leg, pillar) in the middle of a cell's column, from the ground up through
    row ``up_to_h``."""
    lo, hi = g.cell_bounds_m(cell)
    cx, cy = (lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2
    top = g.cell_bounds_m((cell[0], up_to_h, cell[2]))[1][2]
    return Box((cx - side_m / 2, cy - side_m / 2, -0.40), (cx + side_m / 2, cy + side_m / 2, top))


def _wall(g: GridSpec, d: int, gap: set[tuple[int, int]]) -> tuple[Box, ...]:
    """A full wall across layer ``d`` but the (w, h) cells of ``gap``."""
    return tuple(
        _box(g, [(w, h, d), (w, h, d)], below_floor=h == 0)
        for w in range(g.shape[0])
        for h in range(g.shape[1])
        if (w, h) not in gap
    )


def obstacle_worlds(g: GridSpec) -> dict[str, World]:
    """One world of each kind the issue names, every box inside the grid (or below it: the
    space around the grid is taken as free, so nothing may stand there)."""
    s = g.cell_size_m
    top_lo, top_hi = g.cell_bounds_m((0, 2, 1))[0], g.cell_bounds_m((3, 2, 2))[1]
    return {
        # A shelf over the back two layers' top row, open underneath and at the front.
        "overhang": World("overhang", (_box(g, [(0, 2, 1), (3, 2, 2)], below_floor=False),)),
        # A table top over the back layers on four thin legs at its corners.
        "table": World(
            "table",
            (
                Box(tuple(top_lo), (top_hi[0], top_hi[1], top_lo[2] + s / 2)),
                _post(g, (0, 1, 1), 1),
                _post(g, (3, 1, 1), 1),
                _post(g, (0, 1, 2), 1),
                _post(g, (3, 1, 2), 1),
            ),
        ),
        # A wall across the middle layer, full height, with a gap of two cells in its middle row.
        "wall-gap": World(
            "wall-gap",
            (
                _box(g, [(0, 0, 1), (3, 0, 1)]),
                _box(g, [(0, 2, 1), (3, 2, 1)], below_floor=False),
                _box(g, [(0, 1, 1), (0, 1, 1)]),
                _box(g, [(3, 1, 1), (3, 1, 1)]),
            ),
        ),
        # Two thin pillars standing in the grid, full height.
        "pillars": World("pillars", (_post(g, (1, 2, 1), 2), _post(g, (2, 2, 2), 2))),
        # Small boxes near the robot: in the nearest layer and one behind.
        "clutter": World(
            "clutter",
            (
                _box(g, [(0, 0, 0), (0, 0, 0)]),
                _box(g, [(3, 0, 0), (3, 1, 0)]),
                _box(g, [(1, 1, 1), (1, 1, 1)]),
            ),
        ),
    }


def profile_directions() -> list[tuple[float, float]]:
    t = profile().tool
    return [(t.pitch_deg, t.yaw_deg)] + [(p, y) for p, y, _r in t.extra_orientations_deg]


def world_rule() -> ProbeRule:
    """The profile's probe rule with the space over the grid known free (``[grid]
    above_known_free``), which these worlds make true: nothing stands outside their grid."""
    return replace(probe_rule(profile()), from_above=True)


@pytest.mark.parametrize("kind", ["table", "clutter", "wall-gap"])
def test_obstacle_worlds_are_explored_to_the_oracle(kind: str) -> None:
    """Every cell the oracle (the ground truth, the profile's candidate directions) could
    classify, the run did (>= 98 %), nothing against the truth, the arm never in the world."""
    g = world_grid()
    world = obstacle_worlds(g)[kind]
    dirs = [d for d in profile_directions() if direction_pass_or_none(g, d) is not None]
    cells, _at, path = explore_by_direction(world, g, dirs, world_rule())
    _assert_complete(world, g, dirs, cells, world_rule())
    assert arm_world_contacts(model(), path, world, every=5) == []


def test_the_top_row_behind_a_wall_is_learnable_only_with_the_space_above_known_free() -> None:
    """The wall-gap world's top row behind the wall, (0..3, 2, 2): the full-knowledge oracle
    probes each from its neighbour in the row; from nothing known, no probe from inside the
    grid learns one first. With ``above_known_free`` they are probed from above; without it
    (every shipped profile) they are not probe-able from there at all."""
    g = world_grid()
    world = obstacle_worlds(g)["wall-gap"]
    dirs = [d for d in profile_directions() if direction_pass_or_none(g, d) is not None]
    prof = profile()
    tables = [direction_pass(g, d).table for d in dirs]
    body = (prof.body.min_m, prof.body.max_m, model().body_exempt_capsules())
    top_row = {(w, 2, 2) for w in range(4)}
    closed = learnable(g, world, tables, probe_rule(prof), *body)
    opened = learnable(g, world, tables, world_rule(), *body)
    assert not top_row & closed.probeable
    assert top_row <= opened.probeable
    assert closed.probeable <= opened.probeable
    assert any(launch is not None and launch[1] == 3 for _k, launch in opened.how.values())
    assert all(launch is None or launch[1] < 3 for _k, launch in closed.how.values())


def test_a_tip_behind_a_wall_leaves_over_the_top_it_came_in_by() -> None:
    """A wall across the middle layer of a 4-row grid with a 2 x 2 gap (a variant of
    ``wall-gap`` the explorer was not tuned on). Probed from above, the top row behind the
    wall is free; from there the way out through the gap is refused at that direction (the
    stick against the wall) and so is the turn inside the grid. The tip leaves over the top,
    the way it came in, and the run goes on: (1, 1, 2), probe-able only from the gap cell
    (1, 1, 1) at another direction, is classified (it was left blocked when the run could not
    leave)."""
    g = GridSpec.placed((4, 4, 3), 0.06, 0.64, -0.06)
    world = World("wall-gap 4x4x3", _wall(g, 1, {(1, 1), (2, 1), (1, 2), (2, 2)}))
    dirs = [d for d in profile_directions() if direction_pass_or_none(g, d) is not None]
    cells, _at, path = explore_by_direction(world, g, dirs, world_rule())
    assert cells.state((1, 1, 2)) is CellState.FREE
    _assert_complete(world, g, dirs, cells, world_rule())
    assert arm_world_contacts(model(), path, world, every=5) == []


def test_a_turn_refused_as_one_joint_move_goes_through_another_directions_pose() -> None:
    """A table over the back of a 5-wide grid (a variant of ``table`` the explorer was not
    tuned on; tests/obstacle_family.py, BENCHMARKS 3a seventh session). (3, 1, 2), under the
    top beside a leg, is probe-able only held level 20 degrees left, from (3, 0, 2). When the
    run turns to that direction, the one joint move from where the tip waits in front of the
    grid to that direction's pose in front of an entry cell swings the stick into the grid
    (a turn between wrist branches), at every entry cell: the direction was never used and the
    cell was left blocked. Through another direction's pose at the same point, each joint path
    checked, the turn is made and the cell classified."""
    g = GridSpec.placed((5, 3, 3), 0.06, 0.66, -0.04)
    s = g.cell_size_m
    lo, hi = g.cell_bounds_m((1, 2, 1))[0], g.cell_bounds_m((4, 2, 2))[1]
    top = Box(tuple(lo), (hi[0], hi[1], lo[2] + s / 2))
    legs = tuple(_post(g, (w, 1, d), 1) for w in (1, 4) for d in (1, 2))
    world = World("table 5x3x3", (top, *legs))
    dirs = [d for d in profile_directions() if direction_pass_or_none(g, d) is not None]
    cells, at, path = explore_by_direction(world, g, dirs, world_rule())
    assert cells.state((3, 1, 2)) is CellState.FREE
    assert at[(3, 1, 2)] == (0.0, 20.0)
    _assert_complete(world, g, dirs, cells, world_rule())
    assert arm_world_contacts(model(), path, world, every=5) == []


def test_a_turn_stopped_part_way_backs_out_of_the_grid(monkeypatch: pytest.MonkeyPatch) -> None:
    """Pillars in (1, h, 0) and (2, h, 2) of a 3x3x3 grid from 0.604 m (tests/obstacle_family.py
    ``--set new``, pillars seed 1: drawn, not tuned on). A turn of the tool in front of the grid
    passes its whole-path check (the straight joint path) but the arm's path is not that line,
    and the control loop's step ahead stops it with the tip in the near layer. The run went on
    as if the tip were in front of the grid: every later turn began inside it and was refused,
    and (2, 0..1, 1..2), probe-able at 30 down / 30 right, were left blocked. The stopped turn
    now backs out the way it came: whenever the tip is to be in front of the grid and is not
    brought there, it is left outside the grid."""
    from hapex.runtime.explorer.entry import EntryMixin

    g = GridSpec.placed((3, 3, 3), 0.06, 0.604, -0.061, 0.019)
    world = World("pillars seed 1", (_post(g, (1, 2, 0), 2), _post(g, (2, 2, 2), 2)))
    left_inside: list[tuple[float, ...]] = []
    go_to_front = EntryMixin._go_to_front

    async def watched(self: EntryMixin, cell: Index) -> bool:
        ok = await go_to_front(self, cell)
        tip = tuple(float(v) for v in self.rig.executor.tip_m())
        if not ok and self.current is None and g.index_of(tip) is not None:  # type: ignore[arg-type]
            left_inside.append(tip)
        return ok

    monkeypatch.setattr(EntryMixin, "_go_to_front", watched)
    dirs = [d for d in profile_directions() if direction_pass_or_none(g, d) is not None]
    cells, _at, path = explore_by_direction(world, g, dirs, world_rule())
    assert left_inside == []
    for cell in [(2, 0, 1), (2, 0, 2), (2, 1, 1), (2, 1, 2)]:
        assert cells.state(cell) not in (CellState.BLOCKED, CellState.UNKNOWN), cell
    _assert_complete(world, g, dirs, cells, world_rule())
    assert arm_world_contacts(model(), path, world, every=5) == []


def test_a_tip_behind_a_wall_rises_over_an_edge_when_straight_up_is_refused() -> None:
    """A wall across layer 2 of a 4x4x4 grid from 0.644 m with a one-cell gap at (0, 1, 2)
    (tests/obstacle_family.py ``--set new``, wall-gap seed 1: drawn, not tuned on). After the
    probes from above at 50 down / 30 left the tip is in (0, 3, 3), the top row behind the
    wall, and no way out was found: the line straight up is refused near a singularity, the
    transit along the row to a cell with a way up stops on the wall's top. The run ended its
    direction groups there and (0, 1, 3), probe-able from the gap cell held level 45 left, was
    left blocked. Up to a point over an edge of the cell's top face the line passes; the tip
    leaves over the top and the cell is classified."""
    g = GridSpec.placed((4, 4, 4), 0.06, 0.644, -0.029, 0.019)
    world = World("wall-gap seed 1", _wall(g, 2, {(0, 1)}))
    dirs = [d for d in profile_directions() if direction_pass_or_none(g, d) is not None]
    cells, at, path = explore_by_direction(world, g, dirs, world_rule())
    assert cells.state((0, 1, 3)) is CellState.FREE
    assert at[(0, 1, 3)] == (0.0, 45.0)
    _assert_complete(world, g, dirs, cells, world_rule())
    assert arm_world_contacts(model(), path, world, every=5) == []


def test_a_settle_leaves_the_cell_the_stick_rests_in(monkeypatch: pytest.MonkeyPatch) -> None:
    """An overhang over w 1-2, d 1-2 from row 1 to the top of a 4x3x4 grid from 0.658 m
    (tests/obstacle_family.py ``--set new``, overhang seed 3: drawn, not tuned on). Probed
    from above at 50 down / 30 left, (1, 2, 3) behind the box is free; the probe ends 0.6 mm
    short of the cell's centre, the stick 0.6 mm into the box's cell (1, 2, 2) (its margin
    there is below the end tolerance). Every line from there was refused at its first step,
    the fine settle on the planned point too: the tip could not leave, and (3, 1, 2),
    (3, 1, 3) were left blocked. The settle now leaves the cells the stick rests in, as a
    retract does; then the lines pass and the cells are classified."""
    from hapex.runtime.explorer.bookkeeping import ExplorerCore

    g = GridSpec.placed((4, 3, 4), 0.06, 0.658, -0.062, 0.049)
    world = World("overhang seed 3", (_box(g, [(1, 1, 1), (2, 2, 2)], below_floor=False),))
    stopped: list[str] = []
    settled = ExplorerCore._settled_precheck

    async def watched(self: ExplorerCore, p_to: Any, open_cells: frozenset[Index]) -> Any:
        chk = await settled(self, p_to, open_cells)
        if "settle on the planned start stopped" in chk.detail:
            stopped.append(chk.detail)
        return chk

    monkeypatch.setattr(ExplorerCore, "_settled_precheck", watched)
    dirs = [d for d in profile_directions() if direction_pass_or_none(g, d) is not None]
    cells, _at, path = explore_by_direction(world, g, dirs, world_rule())
    assert stopped == []
    assert cells.state((3, 1, 2)) is CellState.FREE
    assert cells.state((3, 1, 3)) is CellState.FREE
    _assert_complete(world, g, dirs, cells, world_rule())
    assert arm_world_contacts(model(), path, world, every=5) == []
