"""The oracle: which cells some candidate probe could classify with full knowledge of the
world (simulated worlds only; benchmarks and tests, never the runtime).

With the ground truth, every cell a world box does not touch is free and the rest are
obstacles. A cell is **probe-able** when, at some candidate direction, a probe of it is possible
(:func:`hapex.core.probe_options.find_probe`: IK at that direction, the probe rule, the straight
probe line with the arm, tool and stick clear of the true obstacles, only the target open to the
stick) from a truly free cell the tip can get to (connected through truly free cells to the
near face), or from outside the grid (in front of a nearest-layer cell, above a top-row one);
a launch inside the grid counts only where the tool can get to it at that direction
(:class:`hapex.core.launch_reach.LaunchReach`: an entry, lines and turns of the tool through
the true free space, each checked; pillars family seed 11's (4, 1, 3) was counted from a
launch none of them reaches).
The run's **completeness** is the share of probe-able cells it classified (free or occupied);
the cells it missed are listed.

Full knowledge lets the oracle launch from, and pass the stick and arm through, truly free cells
no probe can ever classify. :func:`learnable` is the same test with only the knowledge probing
can gain: starting from nothing known, a cell joins when some candidate probe of it is possible
with the cells learned so far (free ones open the scene), until nothing more joins. Knowing more
only ever frees obstacles, so the order does not matter and the result is what any explorer
with these directions could classify at best; the cells probe-able but not learnable need
knowledge no probe can give. With ``through`` it also takes the through probes the explorer
makes last (the stick let through cells not known yet: it finds its target free, or places its
contact in the one opened cell its stick overlaps, or keeps a set of candidate cells the last of
which not found free is occupied); knowing more can then also refuse one (a crossed cell found
occupied), so the fixpoint is what this order of learning gives.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hapex.core.collision import CollisionScene
from hapex.core.grid import CellState, GridSpec, Index
from hapex.core.launch_reach import LaunchReach
from hapex.core.map import ExplorationMap
from hapex.core.probe_options import DirectionTable, ProbeRule, RefusalCache, probeable_cells
from hapex.core.probe_through import (
    ThroughCache,
    contact_candidates,
    first_contact_m,
    forget,
    openable,
    probeable_through,
)
from hapex.core.world import World


def truth_occupied(grid: GridSpec, world: World) -> frozenset[Index]:
    """Cells any world box reaches into."""
    return frozenset(i for i in grid.indices() if world.occupies(*grid.cell_bounds_m(i)))


def reachable_free(grid: GridSpec, occupied: frozenset[Index]) -> frozenset[Index]:
    """Truly free cells connected through truly free cells to the near face (d = 0)."""
    start = [i for i in grid.indices() if i[2] == 0 and i not in occupied]
    seen = set(start)
    queue = deque(start)
    while queue:
        c = queue.popleft()
        for n in grid.neighbours6(c):
            if n not in seen and n not in occupied:
                seen.add(n)
                queue.append(n)
    return frozenset(seen)


@dataclass(frozen=True)
class OracleResult:
    probeable: frozenset[Index]
    occupied: frozenset[Index]
    # How each probe-able cell can be probed: (direction index, launch cell or None = front).
    how: dict[Index, tuple[int, Index | None]]

    def completeness(self, cells: ExplorationMap) -> tuple[float, list[Index]]:
        """(share of probe-able cells the map classified, the ones it missed)."""
        missed = sorted(
            i for i in self.probeable if cells.state(i) not in (CellState.FREE, CellState.OCCUPIED)
        )
        n = len(self.probeable)
        return (1.0 - len(missed) / n if n else 1.0), missed

    def against_truth(self, cells: ExplorationMap) -> list[Index]:
        """Cells the map classified against the ground truth."""
        bad = [i for i in cells.cells(CellState.FREE) if i in self.occupied]
        bad += [i for i in cells.cells(CellState.OCCUPIED) if i not in self.occupied]
        return sorted(bad)


def truth_scene(
    grid: GridSpec,
    body_min_m: Sequence[float],
    body_max_m: Sequence[float],
    body_exempt: Sequence[str] = (),
) -> CollisionScene:
    """The oracles' collision scene (the stick the only part a target's cell is open to), with
    nothing known free yet."""
    scene = CollisionScene(
        grid, body_min_m, body_max_m, stick_parts=("stick",), body_exempt=body_exempt
    )
    scene.sync_free(())
    return scene


def oracle(
    grid: GridSpec,
    world: World,
    tables: Sequence[DirectionTable],
    rule: ProbeRule,
    body_min_m: Sequence[float],
    body_max_m: Sequence[float],
    body_exempt: Sequence[str] = (),
) -> OracleResult:
    occupied = truth_occupied(grid, world)
    free = reachable_free(grid, occupied)
    scene = truth_scene(grid, body_min_m, body_max_m, body_exempt)
    scene.sync_free(i for i in grid.indices() if i not in occupied)
    launches = LaunchReach(tables, scene, grid, free, rule)
    how = probeable_cells(
        tables, scene, grid, free, grid.indices(), rule, launch_ok=launches.reachable
    )
    return OracleResult(frozenset(how), occupied, how)


def learnable(
    grid: GridSpec,
    world: World,
    tables: Sequence[DirectionTable],
    rule: ProbeRule,
    body_min_m: Sequence[float],
    body_max_m: Sequence[float],
    body_exempt: Sequence[str] = (),
    through: bool = False,
) -> OracleResult:
    """The cells a probing run could classify at best (see the module): the fixpoint of
    :func:`probeable_cells` from nothing known, with the ground truth answering each probe.
    ``through``: also the through probes (:mod:`hapex.core.probe_through`), as the explorer
    makes them: only once no ordinary probe is left, and back to the ordinary probes after each
    cell one teaches. The truth answers one by the first contact of the stick's capsule with a
    world box along its line (:func:`first_contact_m`, the axis fixed): none, and the target is
    free (when it truly is); else the opened cells the capsule at that contact overlaps, grown
    by :data:`CONTACT_MARGIN_M`, are its candidates (:func:`contact_candidates`): one is
    occupied; several are kept, and the last one not found free of a set is occupied; none, and
    the crossed cells are not crossed again. Each such line is not asked again, and no through
    probe crosses the unknown cells of an open set but its target. (The run finds its
    candidates where the arm rests after the stop, a few millimetres on: a set may differ by a
    cell.)"""
    occupied = truth_occupied(grid, world)
    scene = truth_scene(grid, body_min_m, body_max_m, body_exempt)
    # Whether the tool can get to a launch, asked in the true free space (a bound from above
    # on what the knowledge learned so far allows).
    truth = truth_scene(grid, body_min_m, body_max_m, body_exempt)
    truth.sync_free(i for i in grid.indices() if i not in occupied)
    launches = LaunchReach(tables, truth, grid, reachable_free(grid, occupied), rule)
    known_free: set[Index] = set()
    how: dict[Index, tuple[int, Index | None]] = {}
    cache: RefusalCache = {}
    lines: ThroughCache = {}
    sets: list[tuple[frozenset[Index], Index, tuple[int, Index | None]]] = []
    unplaced: set[Index] = set()
    boxes = [(b.min_m, b.max_m) for b in world.boxes]

    def learn(t: Index, h: tuple[int, Index | None]) -> None:
        how[t] = h
        if t not in occupied:
            known_free.add(t)
            scene.set_free(t)

    def settle_sets() -> None:
        """Each set whose cells are all free but one unknown: that one is occupied."""
        placed = True
        while placed:
            placed = False
            for cands, _t, h in sets:
                if any(c in how and c in occupied for c in cands):
                    continue
                left = [c for c in cands if c not in known_free]
                if len(left) == 1 and left[0] not in how and left[0] in occupied:
                    learn(left[0], h)
                    placed = True

    def open_cells() -> frozenset[Index]:
        out: set[Index] = {c for c in unplaced if c not in how}
        for cands, target, _h in sets:
            if not any(c in how and c in occupied for c in cands):
                left = [c for c in cands if c not in known_free]
                if len(left) > 1:
                    out.update(c for c in left if c not in how and c != target)
        return frozenset(out)

    def ordinary() -> None:
        changed = True
        while changed:
            changed = False
            for t in grid.indices():
                if t in how:
                    continue
                hit = probeable_cells(
                    tables, scene, grid, known_free, [t], rule, cache=cache,
                    launch_ok=launches.reachable,
                )  # fmt: skip
                if t in hit:
                    learn(t, hit[t])
                    settle_sets()
                    changed = True

    def through_once() -> bool:
        """Through probes in grid order until one teaches a cell (True), or none is left."""
        for t in grid.indices():
            while t not in how:
                unknown = openable(grid, [i for i in grid.indices() if i not in how], known_free,
                                   open_cells())  # fmt: skip
                found = probeable_through(
                    tables, scene, grid, known_free, unknown, [t], rule, cache=lines
                )
                if t not in found:
                    break
                k, launch, crossed = found[t]
                q = tables[k].reach.q_of(launch)
                assert q is not None
                model: Any = tables[k].model
                move = np.asarray(grid.center_m(t), dtype=float) - model.fk_tip(q)[:3, 3]
                stick = [
                    (np.asarray(c.a_m), np.asarray(c.b_m), float(c.radius_m))
                    for c in model.collision_capsules(q)
                    if getattr(c.part, "value", "") == "stick"
                ]
                hits = [first_contact_m(boxes, a, b, r, move) for a, b, r in stick]
                got = [d for d in hits if d is not None]
                if not got:
                    if t in occupied:  # reached without a touch: a sliver; never counted
                        forget(lines, k, t, launch)
                        continue
                    learn(t, (k, launch))
                    settle_sets()
                    return True
                forget(lines, k, t, launch)
                u = move / float(np.linalg.norm(move)) * min(got)
                not_free = [c for c in grid.indices() if c not in known_free]
                cands = contact_candidates(grid, [(a + u, b + u, r) for a, b, r in stick], not_free)
                explained = any(c in how for c in cands)  # known occupied (free ones are not)
                if len(cands) == 1 and not explained:
                    (cell,) = cands
                    if cell in occupied:
                        learn(cell, (k, launch))
                        return True
                elif len(cands) > 1 and not explained:
                    sets.append((cands, t, (k, launch)))
                    settle_sets()
                else:
                    unplaced.update(crossed)
        return False

    while True:
        ordinary()
        if not through or not through_once():
            break
    return OracleResult(frozenset(how), occupied, how)
