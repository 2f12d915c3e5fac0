"""``random``: the seed thesis's random baseline (section 6.2.1).

The tool moves to an unexplored in-layer neighbour chosen at random (with the seed); when
there is none, it goes to the nearest unexplored cell of the layer (breadth-first through
known-free cells, ties at random). Layers are covered one after the other, nearest first, as
for every planner of the thesis (section 4.4).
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


class RandomPlanner(Planner):
    name = "random"

    def next_step(self, cells: ExplorationMap, current: Index, in_reach: Set[Index]) -> Step | None:
        layer = current_layer(cells, in_reach)
        if layer is None:
            return None
        if current[2] == layer:
            near = sorted(
                n
                for n in layer_neighbours(self.grid, current)
                if cells.is_unknown(n) and n in in_reach
            )
            if near:
                return Step(self.rng.choice(near), (current,))
        _, steps = nearest_targets(cells, current, in_reach, cells.layer(layer))
        steps.sort(key=lambda s: s.target)
        return straighten(cells, self.rng.choice(steps))
