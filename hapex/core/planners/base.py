"""What every coverage planner shares: the step it returns and the interface it is stepped by.

A planner is stepped in-process. Each call of :meth:`Planner.next_step` gets the map (what is
known so far), the cell the stick tip is in (always a known-free cell), and the cells the arm
can reach; it answers with the next unknown cell to probe and how to get next to it, or None
when there is nothing left it can approach. It learns the outcome of each probe through the map
(the caller classifies the target free, occupied, or not reachable before the next call).

Moves are between face neighbours (6-neighbourhood). A :class:`Step` is a *probe* of a face
neighbour of the current cell, or a *transit* through known-free cells to a free cell next to
the target followed by the probe. Transit paths never enter a cell that is not known free.
"""

from __future__ import annotations

import random
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Set
from dataclasses import dataclass

from hapex.core.grid import GridSpec, Index
from hapex.core.map import ExplorationMap

Segment = tuple[Index, Index]


def delta(a: Index, b: Index) -> Index:
    """The index step from ``a`` to ``b``."""
    return (b[0] - a[0], b[1] - a[1], b[2] - a[2])


def is_face_neighbour(a: Index, b: Index) -> bool:
    return sum(abs(x) for x in delta(a, b)) == 1


def merge_segments(path: tuple[Index, ...]) -> tuple[Segment, ...]:
    """Merge a path of face-neighbour cells into straight collinear segments.

    ``((0,0,0), (1,0,0), (2,0,0), (2,1,0))`` becomes ``(((0,0,0), (2,0,0)), ((2,0,0), (2,1,0)))``.
    A path of one cell has no segment.
    """
    if len(path) < 2:
        return ()
    segments: list[Segment] = []
    start = path[0]
    direction = delta(path[0], path[1])
    for prev, cur in zip(path[1:], path[2:], strict=False):
        step = delta(prev, cur)
        if step != direction:
            segments.append((start, prev))
            start, direction = prev, step
    segments.append((start, path[-1]))
    return tuple(segments)


@dataclass(frozen=True)
class Step:
    """Probe ``target`` from ``path[-1]`` after travelling ``path`` (known-free cells).

    ``path`` starts at the current cell; a neighbour probe has ``path == (current,)``. The tool
    travels ``len(path) - 1`` cells through free space, then moves one cell into ``target``
    (and back out again if it turns out occupied).
    """

    target: Index
    path: tuple[Index, ...]

    @property
    def launch(self) -> Index:
        """The free cell the probe starts from (a face neighbour of ``target``)."""
        return self.path[-1]

    @property
    def is_transit(self) -> bool:
        return len(self.path) > 1

    @property
    def transit_cells(self) -> int:
        return len(self.path) - 1

    @property
    def segments(self) -> tuple[Segment, ...]:
        """The transit as straight segments between cell indices (empty for a probe)."""
        return merge_segments(self.path)


def check_step(step: Step, cells: ExplorationMap, current: Index, in_reach: Set[Index]) -> None:
    """Raise ``ValueError`` unless ``step`` is legal on ``cells`` from ``current``."""
    if step.path[0] != current:
        raise ValueError(f"step starts at {step.path[0]}, the tool is at {current}")
    for a, b in zip(step.path, step.path[1:], strict=False):
        if not is_face_neighbour(a, b):
            raise ValueError(f"transit jumps from {a} to {b}")
    for c in step.path:
        if not cells.is_free(c):
            raise ValueError(f"transit passes {c}, which is not known free")
    if not is_face_neighbour(step.launch, step.target):
        raise ValueError(f"target {step.target} is not next to {step.launch}")
    if not cells.is_unknown(step.target):
        raise ValueError(f"target {step.target} is already {cells.state(step.target).value}")
    if step.target not in in_reach:
        raise ValueError(f"target {step.target} is out of reach")


def layer_neighbours(grid: GridSpec, index: Index) -> Iterator[Index]:
    """The face neighbours of ``index`` in its own vertical layer (4-neighbourhood)."""
    w, h, d = index
    for n in ((w + 1, h, d), (w - 1, h, d), (w, h + 1, d), (w, h - 1, d)):
        if grid.contains(n):
            yield n


def free_bfs(
    cells: ExplorationMap, start: Index
) -> tuple[dict[Index, int], dict[Index, Index | None]]:
    """Breadth-first search from ``start`` through known-free cells (6-neighbourhood).

    Returns the distance in cells and the parent of each free cell reached. Neighbours are
    expanded in the fixed order of :meth:`GridSpec.neighbours6`, so the result is deterministic.
    """
    dist = {start: 0}
    parent: dict[Index, Index | None] = {start: None}
    queue = deque([start])
    grid = cells.grid
    is_free = cells.is_free
    if type(start) is tuple and all(type(v) is int for v in start):
        # The grid's neighbour table: the same neighbours, the same order, the same objects
        # as neighbours6 makes for a cell of plain ints (the search is in every planner step).
        table = grid.neighbour_table()
        while queue:
            cur = queue.popleft()
            d = dist[cur] + 1
            for n in table.get(cur) or grid.neighbours6(cur):
                if n not in dist and is_free(n):
                    dist[n] = d
                    parent[n] = cur
                    queue.append(n)
        return dist, parent
    while queue:
        cur = queue.popleft()
        for n in grid.neighbours6(cur):
            if n not in dist and is_free(n):
                dist[n] = dist[cur] + 1
                parent[n] = cur
                queue.append(n)
    return dist, parent


def path_to(parent: dict[Index, Index | None], goal: Index) -> tuple[Index, ...]:
    out = [goal]
    p = parent[goal]
    while p is not None:
        out.append(p)
        p = parent[p]
    return tuple(reversed(out))


def straightest_path(cells: ExplorationMap, start: Index, goal: Index) -> tuple[Index, ...]:
    """A shortest path from ``start`` to ``goal`` through known-free cells, with few turns.

    Distances to ``goal`` come from a breadth-first search over free cells; the walk from
    ``start`` then takes, at each cell, a neighbour one step nearer, keeping the previous
    direction whenever it can (so the path merges into few straight segments). Raises
    ``ValueError`` when ``goal`` cannot be reached through free cells.
    """
    if not cells.is_free(start) or not cells.is_free(goal):
        raise ValueError("both ends of a transit must be known free")
    dist, _ = free_bfs(cells, goal)
    if start not in dist:
        raise ValueError(f"no path through known-free cells from {start} to {goal}")
    path = [start]
    direction: Index | None = None
    cur = start
    while cur != goal:
        nearer = [n for n in cells.grid.neighbours6(cur) if dist.get(n, -1) == dist[cur] - 1]
        nearer.sort(key=lambda n: 0 if delta(cur, n) == direction else 1)
        nxt = nearer[0]
        direction = delta(cur, nxt)
        path.append(nxt)
        cur = nxt
    return tuple(path)


def frontier(
    cells: ExplorationMap,
    in_reach: Set[Index],
    candidates: Iterable[Index] | None = None,
) -> dict[Index, list[Index]]:
    """Unknown, in-reach cells next to a known-free cell, each with its free neighbours."""
    out: dict[Index, list[Index]] = {}
    pool = cells.cells() if candidates is None else candidates
    for c in pool:
        if not cells.is_unknown(c) or c not in in_reach:
            continue
        launches = [n for n in cells.grid.neighbours6(c) if cells.is_free(n)]
        if launches:
            out[c] = launches
    return out


def nearest_targets(
    cells: ExplorationMap,
    current: Index,
    in_reach: Set[Index],
    candidates: Iterable[Index] | None = None,
) -> tuple[int, list[Step]]:
    """The unknown cells nearest to ``current`` through known-free cells, as steps.

    Distance of a target = free cells travelled + 1 for the probe. Returns ``(distance,
    steps)`` with every target at the minimum distance (one step each, through the
    deterministic BFS parent path); ``(0, [])`` when no candidate can be approached.
    """
    dist, parent = free_bfs(cells, current)
    front = frontier(cells, in_reach, candidates)
    best: dict[Index, tuple[int, Index]] = {}
    for target, launches in front.items():
        options = [(dist[lc], lc) for lc in launches if lc in dist]
        if options:
            best[target] = min(options)
    if not best:
        return 0, []
    d_min = min(d for d, _ in best.values())
    steps = [Step(t, path_to(parent, lc)) for t, (d, lc) in best.items() if d == d_min]
    return d_min + 1, steps


def straighten(cells: ExplorationMap, step: Step) -> Step:
    """The same step with its transit replaced by :func:`straightest_path` (same length)."""
    if not step.is_transit:
        return step
    return Step(step.target, straightest_path(cells, step.path[0], step.launch))


def current_layer(cells: ExplorationMap, in_reach: Set[Index]) -> int | None:
    """The nearest vertical layer that still holds an approachable unknown cell, or None."""
    front = frontier(cells, in_reach)
    if not front:
        return None
    return min(d for (_, _, d) in front)


class Planner(ABC):
    """A coverage planner over one grid, deterministic for a given ``seed``."""

    name: str = ""
    #: Whether the seed changes the result (random tie-breaks or moves).
    uses_seed: bool = True

    def __init__(self, grid: GridSpec, seed: int = 0) -> None:
        self.grid = grid
        self.seed = seed
        self.rng = random.Random(seed)

    @abstractmethod
    def next_step(self, cells: ExplorationMap, current: Index, in_reach: Set[Index]) -> Step | None:
        """The next cell to probe from ``current`` and the way there; None when done."""


PlannerFactory = Callable[[GridSpec, int], Planner]
