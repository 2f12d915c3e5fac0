"""The last-resort probe: the stick, and only the stick, may cross cells not known yet.

A probe normally opens only its target cell to the stick: everything else it sweeps (stick,
sensor, handle, hand, arm, the whole move) lies in known-free cells. That rule leaves cycles
unexplored: under a table, the cells between the legs are each probe-able only once a
neighbour is known free, and every neighbour only once they are (the stick, 30 cm long, trails
through the cells behind its tip's target). With full knowledge each is probe-able; learning
them needs a probe that lets the stick through a cell not known yet.

The mission allows it: nothing *but the stick* may enter space not yet known free, and a touch
anywhere on it stops the arm and backs it out along the way it came (known free). What such a
probe can conclude:

- the tip reached the target's centre without a contact: the target is free, exactly as for any
  probe (the thesis's criterion); the unknown cells the stick crossed stay unknown (it crossed
  part of each, which proves nothing about the rest);
- a contact: a 3-axis sensor cannot say where along the stick it is, so it may be in the target
  or in any crossed cell: nothing is classified (:data:`AMBIGUOUS`), the line is not asked
  again.

Only the stick's own capsule is let through: a line whose sensor, handle or arm would meet a
cell not known free is refused as before. A cell known occupied, out of reach or blocked is
never opened, nor one with no known-free face neighbour (:func:`openable`). Pure and
synchronous.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Sequence

import numpy as np

from hapex.core.approach import check_line
from hapex.core.collision import CollisionScene
from hapex.core.grid import GridSpec, Index
from hapex.core.probe_options import DirectionTable, ProbeRule

#: What a contact on a through probe tells the map.
AMBIGUOUS = "contact on a probe whose stick crossed cells not known yet: not placed"

#: Rounds of opening the cells a line meets before giving up (each round opens what the last
#: check met; a stick crosses at most a handful of cells).
MAX_ROUNDS = 8

# Lines already decided: (direction, target, launch) -> the through cells found, or None once a
# probe of that line ended on a contact (ambiguous: never asked again, :func:`forget`).
ThroughCache = dict[tuple[int, Index, Index], frozenset[Index] | None]


def openable(
    grid: GridSpec,
    unknown: Collection[Index],
    free: Collection[Index],
    suspect: Collection[Index] = (),
) -> frozenset[Index]:
    """The unknown cells a through probe may let its stick cross: those with a known-free face
    neighbour (a cell walled in by occupied and unknown cells is most likely an obstacle's
    inside; a pocket of free space the probes could not reach borders space they did), and
    none a through probe's stick crossed when it met something (``suspect``: it is in one of
    them or in that probe's target, which one is not known; the target is not excluded: it is
    often free, a cell behind an obstacle whose probe crossed the obstacle)."""
    return frozenset(
        c for c in unknown if c not in suspect and any(n in free for n in grid.neighbours6(c))
    )


def through_cells(
    table: DirectionTable,
    scene: CollisionScene | None,
    q_launch: np.ndarray,
    target_m: np.ndarray,
    target: Index,
    unknown: Collection[Index],
) -> frozenset[Index] | None:
    """The unknown cells (besides ``target``) the stick must cross on the straight probe line
    from ``q_launch`` to ``target_m`` when nothing else may; None when the line is refused for
    another reason (another part in a cell not known free, a known obstacle, reach, a joint
    jump, a singularity) or needs no through cell at all."""
    opened: set[Index] = set()
    for _ in range(MAX_ROUNDS):
        chk = check_line(table.model, scene, q_launch, target_m, frozenset({target, *opened}))
        if chk.ok:
            return frozenset(opened) if opened else None
        new = chk.blocking - opened - {target}
        if not new or any(c not in unknown for c in new):
            return None
        opened |= new
    return None


def find_probe_through(
    table: DirectionTable,
    scene: CollisionScene | None,
    grid: GridSpec,
    free: Collection[Index],
    unknown: Collection[Index],
    target: Index,
    rule: ProbeRule,
    key: int,
    cache: ThroughCache | None = None,
) -> tuple[Index, frozenset[Index]] | None:
    """A launch (a known-free face neighbour) and the unknown cells its stick crosses for a
    through probe of ``target`` at this direction; None if there is none. ``key`` names the
    direction in ``cache``. A cached through set is used again only while all its cells are
    still unknown."""
    reach = table.reach
    if not reach.is_in_reach(target):
        return None
    center = np.asarray(grid.center_m(target), dtype=float)
    for n in grid.neighbours6(target):
        if n not in free or not reach.is_in_reach(n):
            continue
        if not rule.allows(table.axis, center - np.asarray(grid.center_m(n), dtype=float)):
            continue
        ck = (key, target, n)
        if cache is not None and ck in cache:
            got = cache[ck]
            if got is None:
                continue
            if all(c in unknown for c in got):
                return n, got
        q_n = reach.q_of(n)
        assert q_n is not None
        cells = through_cells(table, scene, q_n, center, target, unknown)
        if cells is not None:
            # Only a found set is kept: a refusal may not hold once more is known (a cell
            # becomes openable when a neighbour is found free).
            if cache is not None:
                cache[ck] = cells
            return n, cells
    return None


def probeable_through(
    tables: Sequence[DirectionTable],
    scene: CollisionScene | None,
    grid: GridSpec,
    free: Collection[Index],
    unknown: Collection[Index],
    targets: Iterable[Index],
    rule: ProbeRule,
    first_only: bool = False,
    cache: ThroughCache | None = None,
    keys: Sequence[int] | None = None,
) -> dict[Index, tuple[int, Index, frozenset[Index]]]:
    """Every target with a through probe: ``{target: (table index, launch, through cells)}``
    (the first table in order that has one). ``keys`` name the tables in ``cache`` (their
    indices by default)."""
    names = list(keys) if keys is not None else list(range(len(tables)))
    out: dict[Index, tuple[int, Index, frozenset[Index]]] = {}
    for t in targets:
        for k, table in enumerate(tables):
            hit = find_probe_through(table, scene, grid, free, unknown, t, rule, names[k], cache)
            if hit is not None:
                out[t] = (k, hit[0], hit[1])
                break
        if first_only and out:
            break
    return out


def forget(cache: ThroughCache, key: int, target: Index, launch: Index) -> None:
    """Never ask this line again (its probe ended on an ambiguous contact)."""
    cache[(key, target, launch)] = None
