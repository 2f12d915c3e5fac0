"""What is left at one direction once its planner has nothing more: every probe still possible
there, from the launch that makes it possible, re-entering the grid or turning the tool inside
it to reach that launch; or, once nothing else is left anywhere, the through probes
(:mod:`hapex.core.probe_through`). Used by :func:`hapex.runtime.passes.explore_passes`."""

from __future__ import annotations

import math
from collections.abc import Awaitable, Callable
from typing import TYPE_CHECKING

import numpy as np

from hapex.core.grid import CellState, GridSpec, Index
from hapex.core.map import ExplorationMap
from hapex.core.probe_options import ProbeRule, RefusalCache, is_above, probeable_cells
from hapex.core.probe_through import ThroughCache, forget, openable, probeable_through
from hapex.core.turn_cost import turn_s
from hapex.runtime.explorer import Explorer
from hapex.runtime.motion.joints import JOINT_SPEED_SHARE
from hapex.runtime.offload import off_loop
from hapex.runtime.rig import Rig

if TYPE_CHECKING:
    from hapex.runtime.passes import Pass


async def probe_what_is_left(
    explorer: Explorer,
    rig: Rig,
    grid: GridSpec,
    p: Pass,
    cells: ExplorationMap,
    rule: ProbeRule | None,
    cache: RefusalCache,
    rounds: int = 3,
    turn: Callable[[Index], Awaitable[bool]] | None = None,
    through: tuple[int, ThroughCache, set[Index]] | None = None,
    cross: tuple[int, int] | None = None,
    refused_turns: dict[tuple[Index, Index], int] | None = None,
) -> None:
    """After the planner at this direction has nothing left: every probe still possible at
    this direction, from the launch cell that makes it possible (the planner picks one launch
    per cell; another may be the one that works), nearest first. A launch no path at this
    direction leads to is reached by re-entering the grid, or else by ``turn`` (a turn of the
    tool inside the grid). ``through`` (this direction's key, the cache, the cells crossed by
    through probes whose contact was placed nowhere): the through probes instead
    (:mod:`hapex.core.probe_through`); a line that ends on a contact is never asked again;
    the unknown cells of an open contact candidate set, and those an unplaced contact's probe
    crossed, are not crossed again (what it met is in one of them); any of them may still be
    found free as a probe's target, which is what resolves a set. ``cross``: only the through
    probes across more than ``cross[0]`` and at most ``cross[1]`` unknown cells
    (:func:`hapex.runtime.direction_order.next_through`). ``refused_turns`` (this direction's,
    kept across its groups): ``(target, launch)`` -> the map's version when a turn inside the
    grid to that launch was made and the probe after it refused; not turned for again while
    the map is the same (the same turn lands on the same pose, where the same line is refused:
    the benchmark world's (8, 5, 2) from (8, 4, 2), five turns of 12 s each)."""
    memo = refused_turns if refused_turns is not None else {}
    for _ in range(rounds):
        free = frozenset(cells.cells(CellState.FREE))
        targets = [i for i in grid.indices() if cells.is_unknown(i) and p.reach.is_in_reach(i)]
        crossing: dict[Index, frozenset[Index]] = {}
        unplaced: set[Index] = through[2] if through is not None else set()
        suspect = _suspect(cells, unplaced)
        if through is not None:
            found = await off_loop(
                rig.clock,
                probeable_through,
                [p.table],
                rig.scene,
                grid,
                free,
                openable(grid, [i for i in grid.indices() if cells.is_unknown(i)], free, suspect),
                targets,
                rule or ProbeRule(0.0, 0.0),
                cache=through[1],
                keys=[through[0]],
            )
            if cross is not None:
                found = {t: f for t, f in found.items() if cross[0] < len(f[2]) <= cross[1]}
            inside = {t: launch for t, (_k, launch, _c) in found.items()}
            crossing = {t: c for t, (_k, _l, c) in found.items()}
        else:
            pending = await off_loop(
                rig.clock,
                probeable_cells,
                [p.table],
                rig.scene,
                grid,
                free,
                targets,
                rule or ProbeRule(0.0, 0.0),
                cache=cache,
            )
            inside = {t: launch for t, (_k, launch) in pending.items() if launch is not None}
        if not inside:
            return
        progress = False
        for t, launch in sorted(inside.items(), key=lambda tl: _manhattan(explorer, tl[1])):
            if not cells.is_unknown(t):
                continue
            if is_above(grid, launch):
                if await explorer.probe_from_above(t):
                    progress = progress or not cells.is_unknown(t)
                continue
            if t in crossing and (
                crossing[t] & _suspect(cells, unplaced)
                or not all(cells.is_unknown(c) for c in crossing[t])
            ):
                # Crossed by a through probe that met something since this round began, or
                # the map learned one of its cells meanwhile (asked again next round): no
                # motion towards its launch.
                continue
            cur = explorer.current
            # No way to the launch at this direction from here: in again through a cell of the
            # near face that has one.
            stuck = cur is None or explorer.passable_path(cur, launch) is None
            turned = False
            if stuck and not await reenter_towards(explorer, launch):
                version = cells.grid.cell_count - cells.unknown_count
                if turn is None or memo.get((t, launch)) == version:
                    continue
                if not await turn(launch):
                    continue
                turned = True
            if t in crossing:
                touched = explorer.result.through_contacts
                lost = explorer.result.through_unplaced
                made = await explorer.probe_planned(t, launch, crossing[t])
                met = explorer.result.through_contacts > touched
                if through is not None and met:
                    forget(through[1], through[0], t, launch)
                    if explorer.result.through_unplaced > lost:
                        unplaced.update(crossing[t])
                progress = progress or not cells.is_unknown(t)
            else:
                made = await explorer.probe_planned(t, launch)
                met = False
                if made:
                    progress = progress or not cells.is_unknown(t)
            if turned and not made and not met and cells.is_unknown(t):
                memo[(t, launch)] = cells.grid.cell_count - cells.unknown_count
        if not progress:
            return


def _suspect(cells: ExplorationMap, unplaced: set[Index]) -> frozenset[Index]:
    """The cells no through probe's stick may cross now: the unknown cells of the open contact
    candidate sets (:meth:`ExplorationMap.candidate_cells`), and those a through probe whose
    contact could not be placed crossed."""
    return cells.candidate_cells() | frozenset(c for c in unplaced if cells.is_unknown(c))


async def reenter_towards(explorer: Explorer, launch: Index) -> bool:
    """Leave the grid and enter it again at a nearest-layer cell with a path of cells passable
    at this direction to ``launch``, the quickest first (:func:`reentry_order`); False if there
    is none or it fails."""
    entries: list[tuple[int, Index]] = []
    for e in explorer.passable():
        if e[2] == 0:
            path = explorer.passable_path(e, launch)
            if path is not None:
                entries.append((len(path), e))
    if not entries:
        return False
    if explorer.current is not None and not await explorer.leave_grid():
        return False
    return await enter_free_turning(explorer, reentry_order(explorer, entries))


async def enter_free_turning(explorer: Explorer, entries: list[Index]) -> bool:
    """From outside the grid into the first of the known-free near-face cells ``entries`` that
    takes it: direct turns to the front of each first; turns through another direction's pose
    (:meth:`EntryMixin._turn_via`) only where none has one."""
    for via in (False, True) if explorer.turn_via else (False,):
        explorer.turn_via_now = via
        try:
            for e in entries:
                if await explorer.enter_free(e):
                    return True
        finally:
            explorer.turn_via_now = False
    return False


def reentry_order(explorer: Explorer, entries: list[tuple[int, Index]]) -> list[Index]:
    """The entries ``(path length in cells, cell)`` of a re-entry, by the time it takes from
    where the arm is (out in front of the grid): the turn to the reach table's pose at the
    entry, at the joint moves' share of the joints' speed limits
    (:func:`hapex.core.turn_cost.turn_s`), and its path at transit speed. One direction's
    poses can lie on two branches of the arm across the near face (joint 1 half a turn apart:
    a 7-10 s swing against a few cells more of path); by path length alone the re-entries of
    the benchmark world swung between them three times."""
    rig = explorer.rig
    q0 = rig.executor.measured_q()
    speed = np.asarray(rig.executor.arm.limits.speed_rad_s, dtype=float) * JOINT_SPEED_SHARE
    cell_s = explorer.grid.cell_size_m / explorer.transit_speed_mps

    def cost(n: int, e: Index) -> float:
        q = explorer.reach.q_of(e)
        turn = math.inf if q is None else turn_s(rig.model, q0, q, speed)
        return round(turn + n * cell_s, 3)

    return [e for _c, _n, e in sorted((cost(n, e), n, e) for n, e in entries)]


def _manhattan(explorer: Explorer, cell: Index) -> int:
    cur = explorer.current
    return 0 if cur is None else sum(abs(a - b) for a, b in zip(cur, cell, strict=True))
