"""Through probes (hapex.core.probe_through): once nothing else is left, the stick, and only the
stick, may cross cells not known yet. A cell found free that way is free; a contact on such a
probe is placed in the one cell not known free the stick at rest overlaps, or kept as a set of
candidate cells (journaled, resumed) until all but one are found free.

The world is the obstacle family's pillars seed 2 (tests/obstacle_family.py: 4x4x4 from 0.68 m,
two pillars): (1, 0, 3) and (1, 1, 3), behind the pillar cells, have no ordinary probe even at
the end (every stick that reaches them crosses the free cells (1, h, 2) beside the pillar, which
no probe classifies). About 10 s of CPU per run on the SimClock.
"""

from __future__ import annotations

import numpy as np
import pytest
from obstacle_family import drawn_world
from simrig import model, profile
from test_directions import direction_pass, direction_pass_or_none, explore_by_direction
from test_obstacle_worlds import profile_directions, world_rule

from hapex import mapio
from hapex.core.grid import CellState, Index
from hapex.core.map import Classification, ContactCandidates, ExplorationMap, MapChange
from hapex.core.oracle import learnable, oracle, truth_occupied, truth_scene
from hapex.core.probe_through import contact_candidates, through_cells
from hapex.core.world import Box, World
from hapex.runtime.explorer import Explorer
from hapex.runtime.explorer.probe import ProbeMixin
from hapex.sim.audit import arm_world_contacts

BEHIND: tuple[Index, ...] = ((1, 0, 3), (1, 1, 3))


def _setup(world: World | None = None):  # type: ignore[no-untyped-def]
    fw = drawn_world("pillars", 2)
    g = fw.grid
    dirs = [d for d in profile_directions() if direction_pass_or_none(g, d) is not None]
    tables = [direction_pass(g, d).table for d in dirs]
    prof = profile()
    body = (prof.body.min_m, prof.body.max_m, model().body_exempt_capsules())
    return g, world or fw.world, dirs, tables, body


def test_cells_only_a_stick_through_unknown_cells_reaches_are_found_free() -> None:
    g, world, dirs, tables, body = _setup()
    rule = world_rule()
    plain = learnable(g, world, tables, rule, *body)
    through = learnable(g, world, tables, rule, *body, through=True)
    truth = oracle(g, world, tables, rule, *body)
    # The premise: no ordinary probe can learn them; the oracle (full knowledge) probes them.
    assert all(c in truth.probeable and c not in plain.probeable for c in BEHIND)
    assert all(c in through.probeable for c in BEHIND)
    cells, _at, _path = explore_by_direction(world, g, dirs, rule)
    assert [cells.state(c) for c in BEHIND] == [CellState.FREE, CellState.FREE]
    assert truth.against_truth(cells) == []
    assert truth.completeness(cells)[0] == 1.0


def _with_box(cell: Index) -> World:
    g, base, _dirs, _tables, _body = _setup()
    lo, hi = g.cell_bounds_m(cell)
    return World(f"pillars-2-plus-{cell}", (*base.boxes, Box(tuple(lo), tuple(hi))))


def _spy_through(
    monkeypatch: pytest.MonkeyPatch,
) -> list[tuple[Index, frozenset[Index], bool, tuple[float, ...], frozenset[Index]]]:  # noqa: E501
    """Every through probe made: (target, crossed cells, no contact, line, the cells of the
    candidate sets open when it began)."""
    calls: list[tuple[Index, frozenset[Index], bool, tuple[float, ...], frozenset[Index]]] = []
    original = ProbeMixin._probe_through

    async def spy(self, target, launch_m, through):  # type: ignore[no-untyped-def]
        axis = self.rig.model.exploring_rotation()[:, 2]
        line = tuple(np.round(np.concatenate([launch_m, axis]), 4))
        pending = self.map.candidate_cells()
        ok = await original(self, target, launch_m, through)
        calls.append((target, through, ok, line, pending))
        return ok

    monkeypatch.setattr(ProbeMixin, "_probe_through", spy)
    return calls


def test_a_through_probe_contact_in_one_cell_is_placed_there(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A box filling (1, 0, 3), the target whose through probe crosses (1, 1, 2) and (1, 1, 3):
    the stick meets it with its tip as it enters the target, where the stick at rest overlaps
    no other cell not known free. The contact is placed there: occupied, its contacts.csv row
    names it, the touched point inside it; the learnable oracle takes it too. Fails without
    (main places a through probe's contact nowhere: (1, 0, 3) stays unknown, then blocked)."""
    g, _base, dirs, tables, body = _setup()
    world = _with_box((1, 0, 3))
    calls = _spy_through(monkeypatch)
    rule = world_rule()
    records = []
    original = ProbeMixin._record_contact

    def rec(self, out, target):  # type: ignore[no-untyped-def]
        original(self, out, target)
        records.append((target, self.result.contacts_outside_target))

    monkeypatch.setattr(ProbeMixin, "_record_contact", rec)
    cells, _at, path = explore_by_direction(world, g, dirs, rule)
    truth = oracle(g, world, tables, rule, *body)
    learn = learnable(g, world, tables, rule, *body, through=True)
    assert [(t, ok) for t, _c, ok, _l, _p in calls][:1] == [((1, 0, 3), False)]
    assert cells.state((1, 0, 3)) is CellState.OCCUPIED
    assert ((1, 0, 3), 0) in records  # placed, and the touched point is in the cell
    assert (1, 0, 3) in learn.probeable
    assert cells.candidates() == ()
    assert truth.against_truth(cells) == []
    assert truth.completeness(cells)[0] == 1.0
    assert arm_world_contacts(model(), path, world, every=5) == []


def test_a_contact_on_a_through_probe_keeps_its_candidate_cells(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A box filling (1, 1, 2), a cell the through probe of (1, 0, 3) crosses: its stick meets
    the box on its body with the tip in a free target, the stick at rest across several cells
    not known free. The contact is kept as a candidate set holding the box's cell (nothing is
    classified on it: the target marked occupied would be against the truth), that line is
    not asked again, and no later through probe crosses an unknown cell of a set open when it
    began (fails without: no candidate set at all)."""
    g, _base, dirs, tables, body = _setup()
    world = _with_box((1, 1, 2))
    calls = _spy_through(monkeypatch)
    rule = world_rule()
    cells, _at, path = explore_by_direction(world, g, dirs, rule)
    truth = oracle(g, world, tables, rule, *body)
    assert (1, 1, 2) in truth_occupied(g, world)
    ambiguous = [(t, c, line) for t, c, ok, line, _p in calls if not ok]
    assert ambiguous, calls  # the premise: a through probe met the box
    sets = cells.candidates()
    targets = {t for t, _c, _line in ambiguous}  # (1, 0, 3), or (1, 1, 3) across (1, 1, 2) alone
    assert sets and all((1, 1, 2) in s.cells and s.target in targets for s in sets)
    lines = [(t, line) for t, _c, line in ambiguous]
    assert len(lines) == len(set(lines))  # never the same line (launch, direction) twice
    assert all(not (c & pending) for _t, c, _ok, _l, pending in calls)
    assert truth.against_truth(cells) == []
    assert cells.state((1, 0, 3)) is not CellState.OCCUPIED
    assert arm_world_contacts(model(), path, world, every=5) == []


def test_candidate_cells_are_those_not_known_free_the_stick_overlaps() -> None:
    """The capsule's cells among those given, a cell within the margin included."""
    g, *_ = _setup()
    lo, hi = (np.asarray(v) for v in g.cell_bounds_m((1, 1, 1)))
    mid = (lo + hi) / 2
    # A stick along x (depth) through the cell's middle, 1 mm short of the next cell's face.
    a, b = mid - np.array([0.05, 0.0, 0.0]), np.array([hi[0] - 0.001 - 0.006, mid[1], mid[2]])
    everything = list(g.indices())
    assert contact_candidates(g, [(a, b, 0.006)], everything, 0.0) == {(1, 1, 0), (1, 1, 1)}
    assert contact_candidates(g, [(a, b, 0.006)], everything, 0.0015) == {
        (1, 1, 0), (1, 1, 1), (1, 1, 2),
    }  # fmt: skip
    assert contact_candidates(g, [(a, b, 0.006)], [(1, 1, 1), (3, 3, 3)], 0.0015) == {(1, 1, 1)}


def _explorer(cells: ExplorationMap, journal: list[MapChange]) -> Explorer:
    from simrig import make_rig
    from test_explorer import reach_of

    g = cells.grid
    rig, _clock = make_rig(World("empty", ()), g)
    from hapex.core.planners import make_planner

    return Explorer(rig, g, make_planner("sweep", g, 0), reach_of(g), cells=cells,
                    journal=journal.append)  # fmt: skip


def test_a_candidate_set_is_placed_once_all_but_one_cell_are_found_free() -> None:
    """A set of three candidates: the first found free places nothing, the second places the
    contact in the third (occupied, journaled after the set and the free cells, said in the
    notify line); a set with an occupied cell places nothing more. Fails without (no sets)."""
    g, *_ = _setup()
    journal: list[MapChange] = []
    ex = _explorer(ExplorationMap(g), journal)
    events: list[str] = []
    ex.observer = lambda st: events.append(st.last_event)
    a, b, c = (1, 0, 2), (1, 1, 2), (1, 0, 3)
    s = ContactCandidates(frozenset({a, b, c}), c)
    ex.add_candidates(s)
    ex.add_candidates(ContactCandidates(frozenset({(2, 2, 2), (2, 2, 3)}), (2, 2, 3)))
    ex.classify(a, CellState.FREE)
    assert ex.map.is_unknown(c) and ex.map.open_candidates()[0] == s
    ex.classify(b, CellState.FREE)
    assert ex.map.state(c) is CellState.OCCUPIED
    assert journal[0] == s and journal[-1] == Classification(c, CellState.OCCUPIED)
    assert any(f"placed in {c}" in e for e in events)
    ex.classify((2, 2, 2), CellState.OCCUPIED)  # explains the second set: nothing to place
    ex.classify((3, 3, 3), CellState.FREE)
    assert ex.map.is_unknown((2, 2, 3))
    assert ex.map.open_candidates() == ()
    assert ex.result.candidates_placed_later == 1


def test_resume_keeps_an_open_candidate_set(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """A set journaled and a cell found free, then a kill: the resumed map (journal alone, and
    map.json with the journal) holds the set, still open; the next free cell places it; a set
    already placed before the kill is not placed twice. Fails without (sets not journaled)."""
    g, *_ = _setup()
    s = ContactCandidates(frozenset({(1, 0, 2), (1, 1, 2), (1, 0, 3)}), (1, 0, 3))
    journal = mapio.Journal(tmp_path / mapio.JOURNAL_FILE, g)
    first = _explorer(ExplorationMap(g), [])
    first.journal = journal.append
    first.add_candidates(s)
    first.classify((1, 0, 2), CellState.FREE)
    journal.close()
    resumed = mapio.resume_map(tmp_path, g)
    assert resumed.candidates() == (s,) and resumed.open_candidates() == (s,)
    mapio.save_map(resumed, tmp_path / mapio.MAP_FILE)
    again = mapio.resume_map(tmp_path, g)
    assert again.candidates() == (s,) and again.is_free((1, 0, 2))
    second = _explorer(again, [])
    second.classify((1, 1, 2), CellState.FREE)
    assert second.map.state((1, 0, 3)) is CellState.OCCUPIED
    assert second.map.open_candidates() == ()


def test_through_cells_open_only_unknown_cells_to_the_stick() -> None:
    """At the end of the ordinary probes (the plain learnable cells known), some direction's
    probe of (1, 0, 3) needs the stick through unknown cells only, never the target's own
    cell counted, and none when those cells may not be opened."""
    g, world, dirs, tables, body = _setup()
    rule = world_rule()
    plain = learnable(g, world, tables, rule, *body)
    occupied = truth_occupied(g, world)
    free = {c for c in plain.probeable if c not in occupied}
    unknown = frozenset(c for c in g.indices() if c not in plain.probeable)
    scene = truth_scene(g, *body)
    scene.sync_free(free)
    target = (1, 0, 3)
    end = np.asarray(g.center_m(target))
    found = []
    for table in tables:
        for n in g.neighbours6(target):
            if n in free and table.reach.is_in_reach(n) and table.reach.is_in_reach(target):
                q = table.reach.q_of(n)
                got = through_cells(table, scene, q, end, target, unknown)
                if got is not None:
                    found.append(got)
                    assert target not in got and got <= unknown
                    assert through_cells(table, scene, q, end, target, frozenset()) is None
    assert found
