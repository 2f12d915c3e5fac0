"""Where the tip can travel at one stick direction: the known-free cells whose reach-table pose
is clear of everything not known free, and shortest paths of face neighbours through them.

A cell known free may still be one the tip cannot pass at a given direction: out of reach there
(the arm meets the robot body), or with the stick or the arm in a cell not known free. A launch
cell can then be an island at the direction of its probe: reached only at another direction,
with the tool turned inside the grid (:mod:`hapex.runtime.inside_turn`). Pure and synchronous.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Collection, Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from hapex.core.collision import CollisionScene
from hapex.core.grid import GridSpec, Index
from hapex.core.pivot_turn import LEG_COUNTS, pivot_legs
from hapex.core.planners.base import path_to
from hapex.core.probe_options import DirectionTable, pose_clear
from hapex.core.reach import ReachMap
from hapex.core.turn_cost import turn_s


def passable_cells(
    free: Iterable[Index], reach: ReachMap, model: object, scene: CollisionScene | None
) -> frozenset[Index]:
    """The ``free`` cells in reach whose reach-table pose collides with nothing not known free
    (each pose's answer kept in the scene's memo while it is sure to stand:
    :mod:`hapex.core.answer_memo`)."""
    out = set()
    for c in free:
        q = reach.q_of(c) if reach.is_in_reach(c) else None
        if q is None:
            continue
        if scene is not None and not pose_clear(scene, model, np.asarray(q, dtype=float)):
            continue
        out.add(c)
    return frozenset(out)


def bfs_parents(
    grid: GridSpec, ok: Collection[Index], starts: Iterable[Index]
) -> dict[Index, Index | None]:
    """Breadth-first search through ``ok`` cells from ``starts`` (which may be outside ``ok``):
    the parent of each cell reached (None for a start)."""
    parent: dict[Index, Index | None] = {}
    queue: deque[Index] = deque()
    for s in starts:
        if s not in parent:
            parent[s] = None
            queue.append(s)
    while queue:
        cur = queue.popleft()
        for n in grid.neighbours6(cur):
            if n not in parent and n in ok:
                parent[n] = cur
                queue.append(n)
    return parent


def passable_path(
    grid: GridSpec, ok: Collection[Index], start: Index, goal: Index
) -> tuple[Index, ...] | None:
    """The shortest path of face neighbours from ``start`` (any cell) to ``goal`` through
    ``ok`` cells; None if there is none."""
    if goal != start and goal not in ok:
        return None
    parent = bfs_parents(grid, ok, [start])
    return path_to(parent, goal) if goal in parent else None


@dataclass(frozen=True)
class InsideTurn:
    """A turn of the tool inside the grid between the probe's direction and direction ``via``,
    at the cell ``turn_at``: ``face_path`` from a near-face cell to ``turn_at`` is passable at
    ``via``, ``own_path`` from the anchor (a launch to get to, or the cell the tip is in) to
    ``turn_at`` is passable at the probe's direction, and the turn (the straight joint path
    between the two reach-table poses there, or else a pivot about the tip through ``legs``)
    is clear of everything not known free."""

    via: int
    face_path: tuple[Index, ...]
    own_path: tuple[Index, ...]
    # The poses of the turn from ``via``'s reach-table pose at ``turn_at`` to the probe's
    # direction's (the last): that one pose alone, or a pivot's (:mod:`hapex.core.pivot_turn`).
    legs: tuple[np.ndarray, ...] = field(default=(), compare=False)

    @property
    def turn_at(self) -> Index:
        return self.face_path[-1]


@dataclass(frozen=True)
class TurnTimes:
    """What an inside turn's joint moves and cells cost in time, to rank turns by it: the
    joints' speeds a joint move runs at, the seconds a cell of path takes, and (for a turn
    that enters the grid) the joints the arm turns from to the entry's pose."""

    speed_rad_s: np.ndarray
    cell_s: float
    q_from: np.ndarray | None = None


def plan_inside_turn(
    grid: GridSpec,
    free: Collection[Index],
    tables: Sequence[DirectionTable],
    k: int,
    anchor: Index,
    scene: CollisionScene | None,
    times: TurnTimes | None = None,
) -> InsideTurn | None:
    """The shortest turn (cells travelled at both directions) that links ``anchor`` at
    direction ``k`` with the near face at another direction: in through the near face and on to
    a launch ``anchor``, or from the cell ``anchor`` the tip is in out to the near face, when
    no path at ``k`` does it. None if there is none. With ``times``, the quickest instead: its
    cells and its joint moves (the turn at the cell, and the turn onto the entry's pose from
    ``times.q_from``) by :func:`hapex.core.turn_cost.turn_s`: two directions' poses can lie
    on two branches of the arm, half a turn of the base apart."""
    tk = tables[k]
    ok_k = passable_cells(free, tk.reach, tk.model, scene)
    to_anchor = bfs_parents(grid, ok_k, [anchor])
    best: tuple[float, int, InsideTurn] | None = None
    for j, tj in enumerate(tables):
        if j == k:
            continue
        ok_j = passable_cells(free, tj.reach, tj.model, scene)
        parent = bfs_parents(grid, ok_j, sorted(c for c in ok_j if c[2] == 0))
        for x in sorted(c for c in to_anchor if c in parent and c in ok_j):
            q_j, q_k = tj.reach.q_of(x), tk.reach.q_of(x)
            if q_j is None or q_k is None:
                continue
            face, own = path_to(parent, x), path_to(to_anchor, x)
            cost: float = len(face) + len(own)
            if times is not None:
                cost = _turn_time(tk.model, times, cost, q_j, q_k, tj.reach.q_of(face[0]))
            if best is not None and (cost, j) >= best[:2]:
                continue
            legs = pivot_legs(tk.model, scene, q_j, q_k, grid.center_m(x), (1, *LEG_COUNTS))
            if legs is None:
                continue
            best = (cost, j, InsideTurn(j, face, own, legs))
    return None if best is None else best[2]


def _turn_time(
    model: object,
    times: TurnTimes,
    cells: float,
    q_j: np.ndarray,
    q_k: np.ndarray,
    q_entry: np.ndarray | None,
) -> float:
    """Seconds of an inside turn: its cells, the turn at its cell, the turn onto its entry."""
    t = cells * times.cell_s + turn_s(model, q_j, q_k, times.speed_rad_s)
    if times.q_from is not None and q_entry is not None:
        t += turn_s(model, times.q_from, q_entry, times.speed_rad_s)
    return round(t, 3)
