"""The oracle: which cells some candidate probe could classify with full knowledge of the
world (simulated worlds only; benchmarks and tests, never the runtime).

With the ground truth, every cell a world box does not touch is free and the rest are
obstacles. A cell is **probe-able** when, at some candidate direction, a probe of it is possible
(:func:`hapex.core.probe_options.find_probe`: IK at that direction, the probe rule, the straight
probe line with the arm, tool and stick clear of the true obstacles, only the target open to the
stick) from a truly free cell the tip can get to (connected through truly free cells to the
near face), or from outside the grid (in front of a nearest-layer cell, above a top-row one).
The run's **completeness** is the share of probe-able cells it classified (free or occupied);
the cells it missed are listed.

Full knowledge lets the oracle launch from, and pass the stick and arm through, truly free cells
no probe can ever classify. :func:`learnable` is the same test with only the knowledge probing
can gain: starting from nothing known, a cell joins when some candidate probe of it is possible
with the cells learned so far (free ones open the scene), until nothing more joins. Knowing more
only ever frees obstacles, so the order does not matter and the result is what any explorer
with these directions could classify at best; the cells probe-able but not learnable need
knowledge no probe can give. With ``through`` it also takes the through probes the explorer
makes last (the stick let through cells not known yet: it can find a cell free, never
occupied); knowing more can then also refuse one (a crossed cell found occupied), so the
fixpoint is what this order of learning gives.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hapex.core.approach import check_line
from hapex.core.collision import CollisionScene
from hapex.core.grid import CellState, GridSpec, Index
from hapex.core.map import ExplorationMap
from hapex.core.probe_options import DirectionTable, ProbeRule, RefusalCache, probeable_cells
from hapex.core.probe_through import openable, probeable_through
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
    how = probeable_cells(tables, scene, grid, free, grid.indices(), rule)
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
    ``through``: also the through probes (:mod:`hapex.core.probe_through`, as the explorer
    makes them once nothing else is left): one teaches its target only when the target is
    truly free and the stick, in truth, meets nothing on the way (a contact on one is placed
    nowhere)."""
    occupied = truth_occupied(grid, world)
    scene = truth_scene(grid, body_min_m, body_max_m, body_exempt)
    truth = truth_scene(grid, body_min_m, body_max_m, body_exempt)
    truth.sync_free(i for i in grid.indices() if i not in occupied)
    known_free: set[Index] = set()
    how: dict[Index, tuple[int, Index | None]] = {}
    cache: RefusalCache = {}
    changed = True
    while changed:
        changed = False
        for t in grid.indices():
            if t in how:
                continue
            hit = probeable_cells(tables, scene, grid, known_free, [t], rule, cache=cache)
            if t not in hit and through and t not in occupied:
                unknown = openable(grid, [i for i in grid.indices() if i not in how], known_free)
                crossing = probeable_through(tables, scene, grid, known_free, unknown, [t], rule)
                if t in crossing:
                    k, launch, _cells = crossing[t]
                    q = tables[k].reach.q_of(launch)
                    end = np.asarray(grid.center_m(t), dtype=float)
                    if q is not None and check_line(tables[k].model, truth, q, end, {t}).ok:
                        hit = {t: (k, launch)}
            if t not in hit:
                continue
            how[t] = hit[t]
            if t not in occupied:
                known_free.add(t)
                scene.set_free(t)
            changed = True
    return OracleResult(frozenset(how), occupied, how)
