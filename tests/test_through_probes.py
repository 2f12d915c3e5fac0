"""Through probes (hapex.core.probe_through): once nothing else is left, the stick, and only the
stick, may cross cells not known yet. A cell found free that way is free; a contact on such a
probe is placed nowhere (a 3-axis sensor cannot say where along the stick it was).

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

from hapex.core.grid import CellState, Index
from hapex.core.oracle import learnable, oracle, truth_occupied, truth_scene
from hapex.core.probe_through import through_cells
from hapex.core.world import Box, World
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


def test_a_contact_on_a_through_probe_places_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    """A box filling (1, 1, 2), a cell the through probe of (1, 0, 3) crosses: its stick meets
    the box on its body with the tip short of a free target. The contact is recorded and
    nothing is classified on it (the target marked occupied would be against the truth), and
    that line is not asked again."""
    g, base, dirs, tables, body = _setup()
    lo, hi = g.cell_bounds_m((1, 1, 2))
    world = World("pillars-2-plus", (*base.boxes, Box(tuple(lo), tuple(hi))))
    calls: list[tuple[Index, frozenset[Index], bool, tuple[float, ...]]] = []
    original = ProbeMixin._probe_through

    async def spy(self, target, launch_m, through):  # type: ignore[no-untyped-def]
        axis = self.rig.model.exploring_rotation()[:, 2]
        line = tuple(np.round(np.concatenate([launch_m, axis]), 4))
        ok = await original(self, target, launch_m, through)
        calls.append((target, through, ok, line))
        return ok

    monkeypatch.setattr(ProbeMixin, "_probe_through", spy)
    rule = world_rule()
    cells, _at, path = explore_by_direction(world, g, dirs, rule)
    truth = oracle(g, world, tables, rule, *body)
    assert (1, 1, 2) in truth_occupied(g, world)
    ambiguous = [(t, c, line) for t, c, ok, line in calls if not ok]
    assert ambiguous, calls  # the premise: a through probe met the box
    assert all((1, 1, 2) in c for _t, c, _line in ambiguous)
    lines = [(t, line) for t, _c, line in ambiguous]
    assert len(lines) == len(set(lines))  # never the same line (launch, direction) twice
    # and no through probe after a contact lets its stick through a cell that one crossed
    for i, (_t, _c, ok, _line) in enumerate(calls):
        if not ok:
            assert all(not (c & calls[i][1]) for _t2, c, _ok2, _l2 in calls[i + 1 :])
    assert truth.against_truth(cells) == []
    assert cells.state((1, 0, 3)) is not CellState.OCCUPIED
    assert arm_world_contacts(model(), path, world, every=5) == []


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
