"""The last check before the last word (issue 10 item 4: a cell is blocked only when no
candidate direction gives a safe probe with all that is known at the end).

Once the groups of :func:`hapex.runtime.passes.explore_passes` have nothing left, every cell
still unknown is checked against the final map at every candidate direction, from every launch
(:func:`hapex.core.probe_options.probe_launches`: each free face neighbour whose pose is clear,
the point in front, the point above), and each probe found possible is made: the tip taken out
of the grid first for one from outside, into the grid again (or the tool turned inside it) for
one from a launch no path at that direction leads to. Nothing from an older map decides: the
refusal cache holds a line refused only while every cell it was refused on is still an
obstacle (the map's later knowledge only frees cells), and a probe made and refused here is
asked again once the map has changed. The round repeats until one changes nothing; when the
check classified a cell, the groups go on (what it learned may open more, through probes too),
and the check comes again when they are done. What is left then had no probe, or a probe that
could not be made (its refusal is in the result).

The groups before it make almost every probe this finds (the cost, BENCHMARKS 3a tenth
session); what it adds is the probes the groups' own ways leave out: a launch the planner and
:func:`hapex.runtime.probe_left.probe_what_is_left` do not take (only the first possible launch
of each cell is tried there; probes from the front only as the grid is entered).
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass

from hapex.core.collision import CollisionScene
from hapex.core.grid import CellState, GridSpec, Index
from hapex.core.map import ExplorationMap
from hapex.core.probe_options import (
    DirectionTable,
    ProbeRule,
    RefusalCache,
    is_above,
    probe_launches,
)
from hapex.runtime.explorer import Explorer
from hapex.runtime.offload import off_loop
from hapex.runtime.probe_left import reenter_towards
from hapex.runtime.rig import Rig

# (direction, target, launch) -> the map's revision when that probe was made here.
Made = dict[tuple[int, Index, Index | None], int]


@dataclass(frozen=True)
class FinalCheck:
    """What the last check works with: the rig, the grid, the candidate directions (their
    tables), the shared map, the probe rule and the run's refusal cache; ``to_direction(k)``
    brings the tool to direction ``k`` (out of the grid and turned, or on where it is when it
    is there already) and returns its explorer, or None when it could not;
    ``turn(explorer, k)`` turns the tool inside the grid towards a launch at ``k``."""

    rig: Rig
    grid: GridSpec
    tables: Sequence[DirectionTable]
    cells: ExplorationMap
    rule: ProbeRule
    cache: RefusalCache
    to_direction: Callable[[int], Awaitable[Explorer | None]]
    turn: Callable[[Explorer, int], Callable[[Index], Awaitable[bool]]]


def revision(cells: ExplorationMap) -> int:
    """A number that grows with every change of the map (classifications, corrections and
    contact candidate sets)."""
    return len(cells.history()) + len(cells.candidates())


def possible_probes(
    tables: Sequence[DirectionTable],
    scene: CollisionScene | None,
    grid: GridSpec,
    cells: ExplorationMap,
    rule: ProbeRule,
    cache: RefusalCache,
    made: Made,
) -> list[tuple[int, Index, Index | None]]:
    """Every probe of an unknown cell possible on the map as it is now, at every direction
    from every launch, but those made here since the map last changed: ``(direction, target,
    launch)``, by direction then target."""
    free = frozenset(cells.cells(CellState.FREE))
    now = revision(cells)
    out: list[tuple[int, Index, Index | None]] = []
    unknown = [i for i in grid.indices() if cells.is_unknown(i)]
    for k, table in enumerate(tables):
        for t in unknown:
            for launch in probe_launches(table, scene, grid, free, t, rule, cache=cache):
                if made.get((k, t, launch)) != now:
                    out.append((k, t, launch))
    return out


async def final_check(fc: FinalCheck, max_rounds: int = 8) -> tuple[int, int]:
    """Make every probe still possible (see the module), round after round until a round
    changes nothing; return (probes found possible, cells they classified)."""
    made: Made = {}
    found = learned = 0
    for _ in range(max_rounds):
        todo = await off_loop(
            fc.rig.clock, possible_probes, fc.tables, fc.rig.scene, fc.grid, fc.cells, fc.rule,
            fc.cache, made,
        )  # fmt: skip
        if not todo:
            break
        found += len(todo)
        before = revision(fc.cells)
        unknown_before = fc.cells.unknown_count
        explorer: Explorer | None = None
        at: int | None = None
        for k, t, launch in todo:
            if not fc.cells.is_unknown(t):
                continue
            if at != k:
                explorer, at = await fc.to_direction(k), k
            if explorer is None:
                continue
            made[(k, t, launch)] = revision(fc.cells)
            await _make(explorer, fc.grid, t, launch, fc.turn(explorer, k))
            if not fc.cells.is_unknown(t):
                made.pop((k, t, launch), None)
        learned += unknown_before - fc.cells.unknown_count
        if revision(fc.cells) == before:
            break
    return found, learned


async def _make(
    ex: Explorer,
    grid: GridSpec,
    t: Index,
    launch: Index | None,
    turn: Callable[[Index], Awaitable[bool]],
) -> None:
    """The probe of ``t`` from ``launch`` at ``ex``'s direction, the tip brought there first."""
    if launch is None:
        # From the point in front of the grid: the tip out of the grid first (the way to the
        # front from inside it is no probe's: pillars family seed 6, BENCHMARKS 3a tenth
        # session).
        if ex.current is not None and not await ex.leave_grid():
            return
        if not await ex._go_to_front(t):
            return
        await ex._probe(t, ex.front_point(t), None)
        ex.current = t if ex.map.is_free(t) else None
        return
    if is_above(grid, launch):
        await ex.probe_from_above(t)
        return
    cur = ex.current
    # No way to the launch at this direction from here: in again through a cell of the near
    # face that has one, else the tool turned inside the grid.
    stuck = cur is None or ex.passable_path(cur, launch) is None
    if stuck and not await reenter_towards(ex, launch) and not await turn(launch):
        return
    await ex.probe_planned(t, launch)
