"""The explorer end to end on the simulated rig (SimClock): contact and retract, transits only
through known-free cells, ground truth, determinism, an independent oracle of what can be
classified safely, and resume after an interrupted run (issues 4 and 5)."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from simrig import (
    EMPTY,
    cell_box,
    grid,
    ground_truth_occupied,
    make_rig,
    model,
    profile,
    ready_q,
    record_firmware,
    true_q,
    true_tip,
)

from hapex import mapio
from hapex.core.approach import check_line
from hapex.core.collision import CollisionScene
from hapex.core.control import StopReason
from hapex.core.grid import CellState, GridSpec, Index
from hapex.core.map import Classification, ExplorationMap, Reason
from hapex.core.planners import make_planner
from hapex.core.planners.base import Step
from hapex.core.reach import ReachMap, compute_reach
from hapex.core.world import Box, World, load_world
from hapex.runtime.contact import classify_force
from hapex.runtime.explorer import ExploreAborted, Explorer, ExploreResult
from hapex.runtime.explorer import retract as explorer_joints
from hapex.runtime.motion import MoveKind
from hapex.runtime.rig import Rig

# -- running the explorer ------------------------------------------------------------------


@lru_cache(maxsize=8)
def reach_of(g: GridSpec) -> ReachMap:
    return compute_reach(model(), g, ready_q())


@dataclass
class Run:
    explorer: Explorer
    rig: Rig
    result: ExploreResult | None = None
    error: ExploreAborted | None = None
    after: dict[str, Any] = field(default_factory=dict)


def explore(
    world: World,
    g: GridSpec,
    seed: int = 0,
    planner: str = "sweep",
    cells: ExplorationMap | None = None,
    journal: Callable[[Classification], None] | None = None,
    instrument: Callable[[Explorer, Rig], None] | None = None,
    after: Callable[[Explorer, Rig], dict[str, Any]] | None = None,
) -> Run:
    """One explorer run on a fresh simulated rig; an abort is caught and returned."""
    rig, clock = make_rig(world, g, seed=seed)
    ex = Explorer(rig, g, make_planner(planner, g, seed), reach_of(g), cells=cells, journal=journal)
    # The explorer's machinery at the profile's one direction, probing along every grid axis:
    # the probe rule (default in every explorer, tests/test_directions.py) is lifted here.
    ex.probe_rule = None
    run = Run(ex, rig)
    if instrument is not None:
        instrument(ex, rig)

    async def main() -> None:
        async with rig:
            try:
                run.result = await ex.run()
            except ExploreAborted as e:
                run.error = e
            if after is not None:
                run.after = after(ex, rig)

    clock.run(main())
    return run


def in_reach(g: GridSpec) -> set[Index]:
    r = reach_of(g)
    return {i for i in g.indices() if r.is_in_reach(i)}


def states(cells: ExplorationMap, state: CellState) -> set[Index]:
    return set(cells.cells(state))


# -- contact, occupied, retract ------------------------------------------------------------


def tiny_grid() -> GridSpec:
    """Two cells deep, one wide and high: where cells (1, 1, 0) and (1, 1, 1) of the 4x4x2 grid
    are (in front of the lower middle of the grid, a collision-free entry)."""
    s = profile().grid.cell_size_m
    return GridSpec.placed((1, 1, 2), s, 0.60, -0.10 + s, center_y_m=-s / 2)


def test_contact_in_the_target_cell_marks_it_occupied_and_retracts_to_the_launch_centre() -> None:
    g = tiny_grid()
    world = World("one box", (cell_box(g, (0, 0, 1)),))

    def at_end(ex: Explorer, rig: Rig) -> dict[str, Any]:
        return {"tip": true_tip(rig), "force": rig.monitor.last_force_n}

    run = explore(world, g, after=at_end)
    assert run.error is None
    r = run.result
    assert r is not None
    assert run.explorer.map.state((0, 0, 0)) is CellState.FREE
    assert run.explorer.map.state((0, 0, 1)) is CellState.OCCUPIED
    assert r.contacts == 1 and r.bumps == 1 and r.contacts_outside_target == 0
    assert 0.0 < r.max_overtravel_m <= 0.005
    # The stop was a contact, then the retract brought the tip back to where it launched from.
    reasons = [e.reason for e in run.rig.latch.history]
    assert reasons == [StopReason.CONTACT]
    np.testing.assert_allclose(run.after["tip"], g.center_m((0, 0, 0)), atol=0.002)
    over, _, _ = classify_force(run.after["force"], run.rig.monitor.cfg)
    assert not over and not run.rig.monitor.over_threshold


def test_entry_cell_without_a_collision_free_front_pose_is_blocked_with_a_reason() -> None:
    # The profile places a one-cell-wide grid at y = 0, z = -0.07 m: in front of that cell the
    # wrist (link_6) would touch the robot body, so the arm cannot enter the grid at all.
    g = grid((1, 1, 2))
    run = explore(EMPTY, g)
    assert run.error is None and run.result is not None
    cells = run.explorer.map
    assert cells.is_complete
    assert cells.state((0, 0, 0)) is CellState.BLOCKED
    assert cells.reason((0, 0, 0)) is Reason.NO_SAFE_APPROACH
    assert cells.state((0, 0, 1)) is CellState.BLOCKED
    assert cells.reason((0, 0, 1)) is Reason.ENCLOSED
    assert any("(0, 0, 0)" in r and "front" in r for r in run.result.refusals)


def _free_grid_explorer(at: Index) -> tuple[GridSpec, Rig, Explorer]:
    """An explorer on the empty 4x4x2 grid, every cell known free, the tip taken to be in
    ``at`` (the rig not started: its moves are stubbed by :func:`_stub_moves`)."""
    g = grid((4, 4, 2))
    rig, _clock = make_rig(EMPTY, g)
    ex = Explorer(rig, g, make_planner("sweep", g, 0), reach_of(g))
    for i in g.indices():
        ex.map.classify(i, CellState.FREE)
    ex.current = at
    return g, rig, ex


@dataclass
class _Reached:
    reached: bool = True
    ok: bool = True
    stop: None = None


def _stub_moves(monkeypatch: pytest.MonkeyPatch, ex: Explorer) -> None:
    """Every line move reaches and every check before one passes."""

    async def line(*_a: Any, **_kw: Any) -> _Reached:
        return _Reached()

    monkeypatch.setattr(ex, "_line", line)
    monkeypatch.setattr(ex, "_precheck", lambda *_a: _Reached())
    monkeypatch.setattr(ex, "_check_abort", lambda *_a: None)


def test_leaving_after_an_exit_refused_part_way_plans_from_where_the_tip_stopped(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The exits through the near face are tried in turn. A transit to one stops at the
    corner before a refused segment; the next exit's path starts at the cell the tip is in
    then, not at the cell the search began from (a path from there would have its stopped
    segment retract to a corner the tip never was at: seen on the 10x10x6 benchmark world,
    'retract did not get back', BENCHMARKS 3a seventh session)."""
    _g, _rig, ex = _free_grid_explorer((0, 0, 1))
    starts: list[Index] = []

    async def transit_to(step: Step) -> bool:
        starts.append(step.path[0])
        if len(starts) == 1:
            ex.current = step.path[1]  # stopped at the first corner, the next segment refused
            return False
        ex.current = step.target
        return True

    monkeypatch.setattr(ex, "_transit_to", transit_to)
    monkeypatch.setattr(ex, "transit_refused_again", lambda _step: None)
    _stub_moves(monkeypatch, ex)
    assert asyncio.run(ex.leave_grid())
    assert len(starts) == 2
    assert starts[0] == (0, 0, 1) and starts[1] != (0, 0, 1)
    assert ex.current is None


def test_an_exit_refused_at_a_corner_before_is_not_flown_to_again(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The exits through the near face are tried in turn, and the tip is taken out again and
    again. An exit whose transit was refused at a corner (the segment on from there, checked
    with the arm at rest there) is, with the map unchanged, not flown to that corner again:
    its transit is walked through before the arm moves (the same corners and farthest-corner
    lines) and deferred when it meets that segment (the 10x10x6 benchmark world's direction
    group 4 went back and forth between (9, 0..2, 4) for each of its ~100 exits, every one
    refused near the same singularity, round after round: BENCHMARKS 3a eighth session)."""
    import hapex.runtime.explorer.transit as transit

    g, rig, ex = _free_grid_explorer((0, 0, 1))
    way_out = (3, 3, 0)
    flown: list[Index] = []

    @dataclass
    class Check:
        ok: bool
        q_end: Any = None
        detail: str = ""

    def check(_m: Any, _s: Any, q: Any, p_to: Any, *_a: Any, **_kw: Any) -> Check:
        into = g.index_of(tuple(float(v) for v in p_to))
        refused = into is not None and into[2] == 0 and into != way_out
        return Check(not refused, None if refused else q, "near a singularity" if refused else "")

    async def transit_to(step: Step) -> bool:
        """As the transit: the tip flown to the last corner, the segment on refused there."""
        flown.append(step.target)
        if step.target == way_out:
            ex.current = way_out
            return True
        last = step.segments[-1]
        ex.current = last[0]
        ex.refused_segments[last] = ex._change_count
        return False

    monkeypatch.setattr(transit, "check_line", check)
    monkeypatch.setattr(rig.executor, "measured_q", lambda: ex.reach.q_of(ex.current))
    monkeypatch.setattr(ex, "_transit_to", transit_to)
    _stub_moves(monkeypatch, ex)
    assert asyncio.run(ex.leave_grid())
    assert flown[-1] == way_out and len(flown) > 1  # the first time, each is flown to
    flown.clear()
    ex.current = (0, 0, 1)
    assert asyncio.run(ex.leave_grid())
    assert flown == [way_out]
    again = [c for c, (why, _n) in ex.deferred.items() if "as before, the map unchanged" in why]
    assert len(again) == 15 and way_out not in again
    assert ex.current is None


def test_a_turn_inside_the_grid_stopped_part_way_backs_out_the_way_it_came(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A turn of the tool inside the grid (hapex.runtime.inside_turn) that the control loop's
    step ahead stops part-way backs out through the poses of the path it came by, to where it
    began (RetractMixin._joint_back). A straight joint move back from where it stopped was
    stopped at once as well (tests/obstacle_family.py, seen overhang 4x3x4 shelf d2-3, with
    a walk-through of the exits that was later made less pessimistic), and the tip was left
    part-way through the turn, outside the cell the run took it to be in."""
    import hapex.runtime.inside_turn as inside_turn
    from hapex.core.probe_options import DirectionTable
    from hapex.runtime.motion import MoveOutcome

    _g, rig, ex = _free_grid_explorer((1, 1, 1))
    q_now = np.asarray(ex.reach.q_of((1, 1, 1)), float)
    moves: list[np.ndarray] = []
    backs: list[np.ndarray] = []
    tip = np.zeros(3)

    async def joint_move(q_to: np.ndarray) -> MoveOutcome:
        moves.append(np.asarray(q_to))
        return MoveOutcome(MoveKind.TRANSIT, False, tip, tip, tip)  # stopped, no contact

    async def joint_back(_out: MoveOutcome, q_start: np.ndarray) -> None:
        backs.append(np.asarray(q_start))

    @dataclass
    class Passed:
        ok: bool = True
        detail: str = ""

    monkeypatch.setattr(inside_turn, "check_joint_path", lambda *_a, **_kw: Passed())
    monkeypatch.setattr(rig.executor, "measured_q", lambda: q_now)
    monkeypatch.setattr(ex, "_joint_move", joint_move)
    monkeypatch.setattr(ex, "_joint_back", joint_back)
    _stub_moves(monkeypatch, ex)
    to = DirectionTable(rig.model, ex.reach)
    assert not asyncio.run(inside_turn._turn(ex, to, (1, 1, 1)))
    assert len(moves) == 1  # the turn only: no straight joint move back
    assert len(backs) == 1 and np.array_equal(backs[0], q_now)


# -- transits through known-free cells only --------------------------------------------------


def test_transits_only_pass_through_cells_known_free_at_the_time(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Every firmware cycle of every transit (straight lines and joint moves to the front of
    the grid), the true tip is in a cell known free at that moment or outside the grid, and no
    part of the true arm, tool or stick is in a cell not known free."""
    g = grid((4, 4, 2))
    world = load_world("benchmark")
    samples: list[tuple[np.ndarray, np.ndarray, frozenset[Index]]] = []
    in_transit = [False]

    def instrument(ex: Explorer, rig: Rig) -> None:
        original_line = rig.executor.move_line
        original_joints = explorer_joints.move_joints

        async def move_line(target_m, speed_mps, kind, *args, **kw):  # type: ignore[no-untyped-def]
            in_transit[0] = kind is MoveKind.TRANSIT
            try:
                return await original_line(target_m, speed_mps, kind, *args, **kw)
            finally:
                in_transit[0] = False

        async def move_joints(*args, **kw):  # type: ignore[no-untyped-def]
            in_transit[0] = True
            try:
                return await original_joints(*args, **kw)
            finally:
                in_transit[0] = False

        monkeypatch.setattr(rig.executor, "move_line", move_line)
        monkeypatch.setattr(explorer_joints, "move_joints", move_joints)

        def sample() -> None:
            if in_transit[0]:
                samples.append(
                    (true_tip(rig), true_q(rig), frozenset(ex.map.cells(CellState.FREE)))
                )

        record_firmware(rig, sample)

    run = explore(world, g, instrument=instrument)
    assert run.error is None and run.result is not None
    assert run.result.transits >= 3  # the obstacle makes the planner travel
    lo, hi = model().body_box()
    scene = CollisionScene(g, lo, hi, body_exempt=model().body_exempt_capsules())
    inside = 0
    for tip, q, free in samples:
        cell = g.index_of((float(tip[0]), float(tip[1]), float(tip[2])))
        if cell is not None:
            inside += 1
            assert cell in free, f"transit tip in {cell}, not known free then"
        scene.sync_free(free)
        report = scene.check_open(model().collision_capsules(q), ())
        assert not report.collides, report.describe()
    assert inside > 100  # transits did run inside the grid, through free cells


# -- end to end, ground truth, determinism ---------------------------------------------------


def test_empty_world_every_in_reach_cell_ends_free() -> None:
    g = grid((4, 4, 2))
    run = explore(EMPTY, g)
    assert run.error is None and run.result is not None
    assert states(run.explorer.map, CellState.FREE) == in_reach(g) == set(g.indices())
    assert run.result.contacts == 0 and run.result.bumps == 0


def _approachable_truth(world: World, g: GridSpec) -> tuple[set[Index], set[Index]]:
    """Ground truth (free, occupied) of in-reach cells that border free space: nearest layer,
    or a face neighbour that is in reach and truly free."""
    occ = ground_truth_occupied(world, g)
    reach = in_reach(g)
    free = {i for i in reach if i not in occ}
    occupied = {i for i in reach & occ if i[2] == 0 or any(n in free for n in g.neighbours6(i))}
    return free, occupied


def test_obstacle_world_matches_ground_truth_and_is_deterministic() -> None:
    g = grid((4, 4, 2))
    world = load_world("benchmark")
    free_truth, occupied_truth = _approachable_truth(world, g)
    assert len(occupied_truth) == 9  # the floor object fills 3x3 cells of the second layer
    runs = [explore(world, g, seed=7) for _ in range(2)]
    for run in runs:
        assert run.error is None and run.result is not None
        cells = run.explorer.map
        assert states(cells, CellState.OCCUPIED) == occupied_truth
        assert states(cells, CellState.FREE) == free_truth
        assert run.result.contacts == run.result.bumps == len(occupied_truth)
        assert run.result.contacts_outside_target == 0
        assert cells.is_complete
    a, b = runs
    assert list(a.explorer.map.items()) == list(b.explorer.map.items())
    assert a.explorer.map.history() == b.explorer.map.history()  # same order too
    assert a.result.sim_time_s == b.result.sim_time_s  # type: ignore[union-attr]
    assert a.rig.executor.tool_path_m == b.rig.executor.tool_path_m


def test_the_grid_path_is_the_lines_the_tip_was_moved_along_as_flown(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The explore-time budget's grid path: every line move from where the true tip was when
    it started to where it came to rest, summed; not the planner's path counted in cells
    between its corners, which transits fly straight past (BENCHMARKS 3a, seventh session)."""
    g = grid((4, 4, 2))
    chords: list[float] = []

    def instrument(ex: Explorer, rig: Rig) -> None:
        original_line = rig.executor.move_line

        async def move_line(*args, **kw):  # type: ignore[no-untyped-def]
            start = true_tip(rig)
            out = await original_line(*args, **kw)
            chords.append(float(np.linalg.norm(true_tip(rig) - start)))
            return out

        monkeypatch.setattr(rig.executor, "move_line", move_line)

    run = explore(load_world("benchmark"), g, instrument=instrument)
    assert run.error is None and run.result is not None
    r = run.result
    assert r.transits >= 3 and len(chords) > 20
    # Encoder counts apart (the measured tip against the true one): well under a millimetre
    # a move.
    assert r.grid_path_m == pytest.approx(sum(chords), abs=1e-4 * len(chords))
    assert r.grid_path_m <= r.tool_path_m
    # Counted in cells, the transits' planner corners make the path longer than it was flown.
    assert r.grid_cell_path_m > r.grid_path_m + g.cell_size_m


def test_cells_not_reached_always_carry_a_reason() -> None:
    # Placed far out and high, part of this grid is beyond the arm's reach.
    g = GridSpec.placed((3, 3, 3), 0.06, 0.95, 0.10)
    assert 0 < len(in_reach(g)) < g.cell_count
    run = explore(EMPTY, g)
    assert run.error is None and run.result is not None
    cells = run.explorer.map
    assert cells.is_complete
    not_reached = [
        (i, s, r) for i, s, r in cells.items() if s in (CellState.OUT_OF_REACH, CellState.BLOCKED)
    ]
    assert not_reached
    for _i, _s, reason in not_reached:
        assert reason is not None
    assert states(cells, CellState.OUT_OF_REACH) == set(g.indices()) - in_reach(g)


# -- the oracle: everything that can be classified safely is -------------------------------


def oracle_classified(world: World, g: GridSpec) -> dict[Index, CellState]:
    """Independently of the explorer: repeat, until nothing changes, "an unknown in-reach cell
    whose probe line is accepted by check_line (from a known-free face neighbour's IK, or from
    its front point for the nearest layer) against the scene of the cells known free so far is
    classified by ground truth"."""
    m = model()
    reach = reach_of(g)
    occupied = ground_truth_occupied(world, g)
    lo, hi = m.body_box()
    scene = CollisionScene(g, lo, hi, body_exempt=m.body_exempt_capsules())
    known: dict[Index, CellState] = {}
    todo = [i for i in g.indices() if reach.is_in_reach(i)]

    def launches(cell: Index) -> list[np.ndarray]:
        qs = [
            reach.q_of(n)
            for n in g.neighbours6(cell)
            if known.get(n) is CellState.FREE and reach.q_of(n) is not None
        ]
        if cell[2] == 0:
            front = np.asarray(g.center_m(cell)) - np.array([g.cell_size_m, 0.0, 0.0])
            ik = m.ik_tip(front, reach.q_of(cell))
            if ik.converged and not scene.check_open(m.collision_capsules(ik.q), ()).collides:
                qs.append(ik.q)
        return qs  # type: ignore[return-value]

    changed = True
    while changed:
        changed = False
        for cell in todo:
            if cell in known:
                continue
            target = np.asarray(g.center_m(cell))
            if any(check_line(m, scene, q, target, {cell}).ok for q in launches(cell)):
                state = CellState.OCCUPIED if cell in occupied else CellState.FREE
                known[cell] = state
                if state is CellState.FREE:
                    scene.set_free(cell)
                changed = True
    return known


def overhang_world(g: GridSpec) -> World:
    """A floor object in the second and third layers and an overhang above the gap over it."""

    def span(a: Index, b: Index, name: str) -> Box:
        lo, _ = g.cell_bounds_m(a)
        _, hi = g.cell_bounds_m(b)
        return Box(lo, hi, name)

    return World(
        "overhang",
        (
            span((1, 0, 1), (2, 0, 2), "floor-object"),
            span((0, 3, 1), (3, 3, 2), "overhang"),
        ),
    )


def test_explorer_classifies_everything_the_oracle_can_and_never_wrongly_blocks() -> None:
    g = grid((4, 4, 3))
    world = overhang_world(g)
    oracle = oracle_classified(world, g)
    run = explore(world, g)
    assert run.error is None and run.result is not None
    cells = run.explorer.map
    assert run.result.contacts_outside_target == 0
    missing = {i: s for i, s in oracle.items() if cells.state(i) is not s}
    assert not missing, f"the oracle classified these, the explorer did not: {missing}"
    # Nothing the oracle could classify was reported blocked; every blocked cell has a reason.
    for i in states(cells, CellState.BLOCKED):
        assert i not in oracle
        assert cells.reason(i) is not None
    # The world is not trivial: there are contacts, and free cells under the overhang that no
    # safe probe reaches (the stick, tilted up behind its tip, would cross the overhang).
    assert any(s is CellState.OCCUPIED for s in oracle.values())
    occ = ground_truth_occupied(world, g)
    shadowed = in_reach(g) - set(oracle) - occ
    assert shadowed and all(i[2] == 2 for i in shadowed)
    # Ground truth agrees with every classification the explorer made.
    assert states(cells, CellState.OCCUPIED) <= occ
    assert not (states(cells, CellState.FREE) & occ)


# -- resume ----------------------------------------------------------------------------------


def test_resume_after_an_operator_stop_loses_nothing_and_ends_as_an_uninterrupted_run(
    tmp_path: Path,
) -> None:
    g = grid((4, 4, 2))
    world = load_world("benchmark")
    full = explore(world, g)
    assert full.error is None

    n_stop = 12
    journal = mapio.Journal(tmp_path / mapio.JOURNAL_FILE, g)
    lines: list[Classification] = []
    holder: dict[str, Rig] = {}

    def journal_and_interrupt(change: Classification) -> None:
        journal.append(change)
        lines.append(change)
        if len(lines) == n_stop:
            rig = holder["rig"]
            rig.latch.trip(StopReason.OPERATOR, rig.clock.now_s(), "test: operator stop")

    first = explore(
        world,
        g,
        journal=journal_and_interrupt,
        instrument=lambda _ex, rig: holder.__setitem__("rig", rig),
    )
    journal.close()
    assert first.error is not None, "the operator stop was ignored: the run went on"
    assert first.error.reason is StopReason.OPERATOR
    assert len(lines) == n_stop  # stopped at once: nothing classified after the stop
    # The journal alone (no map saved, as after a kill) restores every classified cell.
    resumed = mapio.resume_map(tmp_path, g)
    assert [c for c in resumed.history()] == lines
    for c in lines:
        assert resumed.state(c.index) is c.state

    journal2 = mapio.Journal(tmp_path / mapio.JOURNAL_FILE, g)
    second = explore(world, g, cells=resumed, journal=journal2.append)
    journal2.close()
    assert second.error is None
    final = second.explorer.map
    for c in lines:
        assert final.state(c.index) is c.state  # nothing lost
    assert final.is_complete
    assert dict((i, (s, r)) for i, s, r in final.items()) == dict(
        (i, (s, r)) for i, s, r in full.explorer.map.items()
    )
    # The journal on disk now holds the whole run.
    assert mapio.resume_map(tmp_path, g).counts() == full.explorer.map.counts()


@pytest.mark.parametrize("n_stop", [1, 5])
def test_operator_stop_early_in_the_run_is_honoured(n_stop: int) -> None:
    g = grid((4, 4, 2))
    lines: list[Classification] = []
    holder: dict[str, Rig] = {}

    def interrupt(change: Classification) -> None:
        lines.append(change)
        if len(lines) == n_stop:
            rig = holder["rig"]
            rig.latch.trip(StopReason.OPERATOR, rig.clock.now_s(), "test: operator stop")

    run = explore(
        load_world("benchmark"),
        g,
        journal=interrupt,
        instrument=lambda _ex, rig: holder.__setitem__("rig", rig),
    )
    assert run.error is not None and run.error.reason is StopReason.OPERATOR
    assert len(lines) == n_stop


def test_operator_stop_while_a_contact_holds_the_latch_is_honoured() -> None:
    """The latch keeps its first event: an operator stop arriving while a contact stop holds
    it (here: as the bumped cell is journaled, before the retract) must still end the run."""
    g = grid((4, 4, 2))
    lines: list[Classification] = []
    stopped: list[Classification] = []
    holder: dict[str, Rig] = {}

    def interrupt(change: Classification) -> None:
        lines.append(change)
        rig = holder["rig"]
        if change.state is CellState.OCCUPIED and not stopped:
            stopped.append(change)
            assert rig.latch.event is not None
            assert rig.latch.event.reason is StopReason.CONTACT
            rig.latch.trip(StopReason.OPERATOR, rig.clock.now_s(), "test: operator stop")

    run = explore(
        load_world("benchmark"),
        g,
        journal=interrupt,
        instrument=lambda _ex, rig: holder.__setitem__("rig", rig),
    )
    assert run.error is not None and run.error.reason is StopReason.OPERATOR
    assert lines[-1].state is CellState.OCCUPIED  # nothing classified after the stop
    assert sum(1 for c in lines if c.state is CellState.OCCUPIED) == 1
