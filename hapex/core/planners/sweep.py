"""``sweep``: hapex's own planner, shorter than ``compact`` in cluttered layers.

Every probe costs one cell whatever it finds (a move into a free cell, or a bump into an
occupied one and back), so the only waste above the lower bound is travel through cells already
known: transits. ``sweep`` is built to need few and short ones:

1. *Nearest first.* Candidates are all approachable unknown cells of the current layer, ranked
   first by the travel they need through known-free cells (0 for a face neighbour). The arm can
   reach any known-free cell directly, so nothing is gained by only looking at neighbours.
2. *Bump what is probably solid before moving on.* A bump leaves the tool where it is, so a
   probe of a cell that is probably occupied costs nothing in position: do those first, while
   they are next to the tool, instead of coming back for them. A cell is probably occupied when
   it continues a known obstacle: the cell beyond it along the probe direction is occupied, or
   its neighbour in the previous layer is (obstacles extend in depth), or the obstacle's face
   runs on sideways (a neighbour across the probe direction is occupied while the cell beside
   the launch cell is free).
3. *Keep the unknown in one piece.* Prefer the probe that does not cut the layer's open cells
   into separate pockets (each pocket left behind costs a transit back). Open cells are the
   unknown ones, except those whose neighbour in the previous layer is occupied: those are
   probably solid too, so a pocket walled in by them is a pocket all the same. Pockets whose
   every cell touches a known obstacle look like obstacle interior and do not count.
4. *Hug what is known* (Warnsdorff's rule, in Pohl's form, as the thesis's section 4.3 relates
   it): prefer the cell with the most closed in-layer sides, a side being closed when the
   neighbour there is classified (the compact heuristic's f) or is beyond the grid's edge (the
   thesis's f counts edge cells as ordinary; counting the edge keeps the unexplored region from
   leaving strips along the boundary).
5. *Sweep.* Remaining ties go to the boustrophedon order: keep the heading, then the lower row.

Layers are covered nearest first (``d = 0``), as in the thesis, and the next layer starts where
the last one ended. Deterministic: no random choice (the seed is unused).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Set

from hapex.core.grid import CellState, GridSpec, Index
from hapex.core.map import ExplorationMap
from hapex.core.planners.base import (
    Planner,
    Step,
    current_layer,
    delta,
    free_bfs,
    frontier,
    layer_neighbours,
    path_to,
    straighten,
)


class SweepPlanner(Planner):
    name = "sweep"
    uses_seed = False

    def __init__(self, grid: GridSpec, seed: int = 0) -> None:
        super().__init__(grid, seed)
        self.heading: Index | None = None

    # -- cell features ---------------------------------------------------------------------

    def likely_occupied(self, cells: ExplorationMap, launch: Index, target: Index) -> bool:
        """Whether ``target`` continues a known obstacle (see module doc, rule 2)."""
        step = delta(launch, target)
        beyond = (target[0] + step[0], target[1] + step[1], target[2] + step[2])
        if self.grid.contains(beyond) and cells.state(beyond) is CellState.OCCUPIED:
            return True
        w, h, d = target
        if d > 0 and cells.state((w, h, d - 1)) is CellState.OCCUPIED:
            return True
        # the surface of a known obstacle continues sideways: a neighbour of the target across
        # the probe direction is occupied while the cell beside the launch cell is free
        for side in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0)):
            if side[0] * step[0] + side[1] * step[1] + side[2] * step[2]:
                continue
            t_side = (w + side[0], h + side[1], d + side[2])
            l_side = (launch[0] + side[0], launch[1] + side[1], launch[2] + side[2])
            if (
                self.grid.contains(t_side)
                and cells.state(t_side) is CellState.OCCUPIED
                and cells.is_free(l_side)
            ):
                return True
        return False

    def closed_sides(self, cells: ExplorationMap, x: Index) -> int:
        """In-layer sides of ``x`` that are classified or beyond the grid's edge (rule 4)."""
        inside = list(layer_neighbours(self.grid, x))
        return 4 - len(inside) + sum(1 for n in inside if not cells.is_unknown(n))

    def is_open(self, cells: ExplorationMap, x: Index) -> bool:
        """Unknown and not probably solid behind a known obstacle (rule 3)."""
        if not cells.is_unknown(x):
            return False
        w, h, d = x
        return not (d > 0 and cells.state((w, h, d - 1)) is CellState.OCCUPIED)

    def pocket(
        self, cells: ExplorationMap, start: Index, without: Index, stop: Set[Index]
    ) -> set[Index]:
        """Open in-layer cells connected to ``start`` avoiding ``without``.

        The search ends early, returning what it has, once it has met every cell of ``stop``.
        """
        seen = {start}
        missing = set(stop) - seen
        queue = deque([start])
        while queue and missing:
            cur = queue.popleft()
            for n in layer_neighbours(self.grid, cur):
                if n != without and n not in seen and self.is_open(cells, n):
                    seen.add(n)
                    missing.discard(n)
                    queue.append(n)
        return seen

    def looks_solid(self, cells: ExplorationMap, pocket: set[Index]) -> bool:
        """Whether every cell of ``pocket`` touches a known occupied cell (obstacle interior)."""
        return all(
            any(cells.state(n) is CellState.OCCUPIED for n in self.grid.neighbours6(c))
            for c in pocket
        )

    def splits_unknown(self, cells: ExplorationMap, x: Index) -> int:
        """How many pockets of the layer's open cells, cut off from the rest once ``x`` is
        known, would be left behind (pockets that look like obstacle interior do not count)."""
        around = [n for n in layer_neighbours(self.grid, x) if self.is_open(cells, n)]
        if len(around) < 2:
            return 0
        pockets: list[set[Index]] = []
        left = list(around)
        while left:
            s = left.pop(0)
            found = self.pocket(cells, s, x, set(left))
            pockets.append(found)
            left = [n for n in left if n not in found]
        if len(pockets) < 2:
            return 0
        # the largest pocket is the rest of the layer; the others are left behind
        pockets.sort(key=len)
        return sum(1 for p in pockets[:-1] if not self.looks_solid(cells, p))

    def rank(
        self, cells: ExplorationMap, launch: Index, target: Index, move: Index
    ) -> tuple[int, ...]:
        """Sort key among equally near candidates (smaller is better; module doc rules 2-5)."""
        return (
            0 if self.likely_occupied(cells, launch, target) else 1,
            self.splits_unknown(cells, target),
            -self.closed_sides(cells, target),
            0 if move == self.heading else 1,
            target[1],
            target[0] if target[1] % 2 == 0 else -target[0],
        )

    # -- decision --------------------------------------------------------------------------

    def next_step(self, cells: ExplorationMap, current: Index, in_reach: Set[Index]) -> Step | None:
        layer = current_layer(cells, in_reach)
        if layer is None:
            return None
        front = frontier(cells, in_reach, cells.layer(layer))
        # the face neighbours of the tool need no travel: when there is one, no search
        options: list[tuple[int, Index, Index]] = [
            (0, t, current) for t in self.grid.neighbours6(current) if t in front
        ]
        parent: dict[Index, Index | None] = {current: None}
        if not options:
            dist, parent = free_bfs(cells, current)
            for target, launches in front.items():
                reached = [(dist[lc], lc) for lc in launches if lc in dist]
                if reached:
                    travel, launch = min(reached)
                    options.append((travel, target, launch))
        if not options:
            return None
        nearest = min(o[0] for o in options)
        best_key: tuple[int, ...] | None = None
        best: Step | None = None
        for travel, target, launch in options:
            if travel != nearest:
                continue
            move = delta(launch, target)
            key = self.rank(cells, launch, target, move)
            if best_key is None or key < best_key:
                best_key = key
                best = Step(target, path_to(parent, launch))
        if best is None:
            return None
        self.heading = delta(best.launch, best.target)
        return straighten(cells, best)
