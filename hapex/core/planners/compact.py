"""``compact``: the seed thesis's compact space heuristic (sections 4.3 and 4.4), exactly.

In each vertical layer, nearest layer (``d = 0``) first, the tool in cell ``c`` moves to the
unvisited in-layer neighbour (4-neighbourhood) ``n = argmax f(j)`` with (equation 4.2)::

    f(x) = |{i in N_x : i explored}| + |{j in N_x : j known obstacle}|   if x is unvisited
    f(x) = 0                                                              otherwise

so f counts the classified in-layer neighbours of an unknown cell (free cells are explored;
occupied, out-of-reach and blocked cells are known obstacles). The grid boundary is not counted
(the thesis treats edge cells as ordinary cells). A tie is broken by the larger sum of f over
the candidate's own in-layer neighbours, then at random with the seed. When no neighbour is
left, the tool goes to the nearest unvisited cell of the layer (breadth-first through
known-free cells, 6-neighbourhood); ties among equally near cells are broken by the same two
rules. A layer is done when none of its unknown cells can be approached; the next layer
(``d + 1``) starts where the last one ended. A cell of a nearer layer that only becomes
approachable from a farther one (a pocket open toward the far side) is taken up as soon as it
can be approached: the current layer is always the nearest with an approachable unknown cell.
"""

from __future__ import annotations

from collections.abc import Set

from hapex.core.grid import Index
from hapex.core.map import ExplorationMap
from hapex.core.planners.base import (
    Planner,
    Step,
    current_layer,
    layer_neighbours,
    nearest_targets,
    straighten,
)


class CompactPlanner(Planner):
    name = "compact"

    def f(self, cells: ExplorationMap, x: Index) -> int:
        """Equation 4.2: classified in-layer neighbours of an unvisited cell, else 0."""
        if not cells.is_unknown(x):
            return 0
        return sum(1 for n in layer_neighbours(self.grid, x) if not cells.is_unknown(n))

    def neighbour_sum(self, cells: ExplorationMap, x: Index) -> int:
        """The tie-break: the sum of f over the in-layer neighbours of ``x``."""
        return sum(self.f(cells, n) for n in layer_neighbours(self.grid, x))

    def choose(self, cells: ExplorationMap, candidates: list[Index]) -> Index:
        """argmax f, then argmax of the neighbours' sum of f, then random (seeded)."""
        best_f = max(self.f(cells, c) for c in candidates)
        tied = [c for c in candidates if self.f(cells, c) == best_f]
        if len(tied) > 1:
            best_s = max(self.neighbour_sum(cells, c) for c in tied)
            tied = [c for c in tied if self.neighbour_sum(cells, c) == best_s]
        tied.sort()
        return tied[0] if len(tied) == 1 else self.rng.choice(tied)

    def next_step(self, cells: ExplorationMap, current: Index, in_reach: Set[Index]) -> Step | None:
        layer = current_layer(cells, in_reach)
        if layer is None:
            return None
        if current[2] == layer:
            near = [
                n
                for n in layer_neighbours(self.grid, current)
                if cells.is_unknown(n) and n in in_reach
            ]
            if near:
                return Step(self.choose(cells, near), (current,))
        _, steps = nearest_targets(cells, current, in_reach, cells.layer(layer))
        by_target = {s.target: s for s in steps}
        return straighten(cells, by_target[self.choose(cells, list(by_target))])
