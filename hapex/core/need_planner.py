"""Explore only what a move needs: the planner of ``hapex probe``.

It holds a set of *needed* cells (cells that must be known before the arm may make some move)
and answers, like a coverage planner, the next probe to make. Everything else is left unknown.

- A needed cell is probed from a free neighbour the tip can reach through known-free cells, or,
  in the nearest layer, from the free point in front of the grid. A probe's own sweep
  (:mod:`hapex.core.sweep`: the cells the stick, tool and arm pass) must lie in known-free cells
  but for the target; when it does not, the unknown cells of the cheapest sweep become needed
  too (they are explored first), and a sweep through an occupied, blocked or out-of-reach cell
  rules that launch out.
- A needed cell with no launch at all gets the shortest chain of unknown cells from the free
  space (or the near face) to it added to the needs.
- A probe is made only along a step the probe rule allows at the stick's direction (``allows``:
  launch cell or None for the front, target), as the explorer's probes are.
- Among the probes that can be made now, the nearest is taken (cells travelled through free
  space; leaving the grid to enter from the front counts the way out and along the face).

Pure and deterministic: the sweeps come from a :class:`hapex.core.sweep.SweepCache`-like object
(``probe(launch, target)``, ``from_front(target)``), the map and the cells in reach from the
caller.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable, Set
from dataclasses import dataclass
from typing import Any, Protocol

from hapex.core.grid import GridSpec, Index
from hapex.core.map import ExplorationMap
from hapex.core.planners.base import Planner, Step, free_bfs, path_to
from hapex.core.sweep import Sweep


class Sweeps(Protocol):
    def probe(self, launch: Index, target: Index) -> Sweep: ...

    def from_front(self, target: Index) -> Sweep: ...


@dataclass(frozen=True)
class NeedStep:
    """Probe ``target``: after travelling ``path`` (known-free cells, from the current cell to
    the launch), or from the free point in front of the grid (``from_front``, empty path)."""

    target: Index
    path: tuple[Index, ...] = ()
    from_front: bool = False

    @property
    def step(self) -> Step:
        return Step(self.target, self.path)


def _manhattan(a: Index, b: Index) -> int:
    return sum(abs(x - y) for x, y in zip(a, b, strict=True))


class NeedPlanner(Planner):
    name = "need"
    uses_seed = False

    def __init__(
        self,
        grid: GridSpec,
        sweeps: Sweeps,
        needs: Iterable[Index] = (),
        near: Callable[[], Index | None] = lambda: None,
        allows: Callable[[Index | None, Index], bool] = lambda _launch, _target: True,
    ) -> None:
        super().__init__(grid, 0)
        # Whether the probe rule allows probing a target from a launch cell (None: from the
        # free point in front of the grid) at the stick's direction.
        self.allows = allows
        self.sweeps = sweeps
        self.needs: set[Index] = set(needs)
        # Where the tip is when it is outside the grid (the cell it faces), for the cost of an
        # entry from the front.
        self.near = near

    def __deepcopy__(self, memo: dict[int, Any]) -> NeedPlanner:
        # The explorer copies its planner to ask "what if this cell is free"; the sweeps are
        # geometry, shared.
        other = NeedPlanner(self.grid, self.sweeps, self.needs, self.near, self.allows)
        return other

    def add(self, cells: Iterable[Index]) -> None:
        self.needs.update(cells)

    def outstanding(self, cells: ExplorationMap, in_reach: Set[Index]) -> set[Index]:
        """Needed cells still unknown that the arm can reach."""
        return {c for c in self.needs if cells.is_unknown(c) and c in in_reach}

    def unresolved(self, cells: ExplorationMap) -> set[Index]:
        """Needed cells that are not known free (unknown, occupied, blocked, out of reach)."""
        return {c for c in self.needs if not cells.is_free(c)}

    # -- the Planner interface (the explorer asks it, also hypothetically while blending) -----
    def next_step(self, cells: ExplorationMap, current: Index, in_reach: Set[Index]) -> Step | None:
        nxt = self.next(cells, current, in_reach)
        if nxt is None or nxt.from_front:
            return None
        return nxt.step

    # -- the probe to make next ----------------------------------------------------------------
    def _blocking(
        self, sweep: Sweep, target: Index, cells: ExplorationMap, in_reach: Set[Index]
    ) -> set[Index] | None:
        """The unknown cells a probe still needs; None if the probe cannot be made at all."""
        if not sweep.feasible:
            return None
        pre = {c for c in sweep.needed if c != target and not cells.is_free(c)}
        if any(not cells.is_unknown(c) or c not in in_reach for c in pre):
            return None
        return pre

    def _at_rest(self, launch: Index) -> frozenset[Index]:
        """The cells the arm, tool and stick touch with the tip resting at ``launch``'s centre
        (the reach table's pose): a target among them cannot be probed from there, the arm
        cannot be at the launch before the target is known free (at 35 degrees down, 60 right
        the stick at rest in a cell trails over the cell beside it: the probe of that cell
        from there was chosen, and its transit refused, again and again)."""
        line = getattr(self.sweeps, "line", None)
        if line is None:
            return frozenset()
        c = self.grid.center_m(launch)
        sw = line(launch, c, c)
        return sw.needed if sw.feasible else frozenset()

    def next(
        self, cells: ExplorationMap, current: Index | None, in_reach: Set[Index]
    ) -> NeedStep | None:
        inside = current is not None and cells.is_free(current)
        for _ in range(4 * self.grid.cell_count):
            targets = sorted(self.outstanding(cells, in_reach))
            if not targets:
                return None
            dist, parent = free_bfs(cells, current) if inside else ({}, {})  # type: ignore[arg-type]
            ready: list[tuple[float, Index, NeedStep]] = []
            waiting: list[tuple[int, float, Index, set[Index]]] = []
            for t in targets:
                for launch in self.grid.neighbours6(t):
                    if launch not in dist or not self.allows(launch, t):
                        continue
                    pre = self._blocking(self.sweeps.probe(launch, t), t, cells, in_reach)
                    if pre is None or t in self._at_rest(launch):
                        continue
                    cost = float(dist[launch])
                    if pre:
                        waiting.append((len(pre - self.needs), cost, t, pre))
                    else:
                        ready.append((cost, t, NeedStep(t, path_to(parent, launch))))
                if t[2] == 0 and self.allows(None, t):
                    pre = self._blocking(self.sweeps.from_front(t), t, cells, in_reach)
                    if pre is None:
                        continue
                    cost = self._front_cost(t, current if inside else None, dist)
                    if pre:
                        waiting.append((len(pre - self.needs), cost, t, pre))
                    else:
                        ready.append((cost, t, NeedStep(t, (), True)))
            if ready:
                return min(ready, key=lambda r: (r[0], r[1]))[2]
            waiting = [w for w in waiting if w[0] > 0]
            if waiting:
                _, _, _, pre = min(waiting, key=lambda w: (w[0], w[1], w[2]))
                self.needs.update(pre)
                continue
            chain = self._chain(cells, in_reach, set(targets), set(dist))
            if not chain:
                return None
            self.needs.update(chain)
        return None

    def _front_cost(self, target: Index, current: Index | None, dist: dict[Index, int]) -> float:
        """Out of the grid through the near face (when inside), then along it to ``target``."""
        if current is None:
            near = self.near()
            return float(_manhattan(near, target)) if near is not None else 0.0
        exits = [(d + _manhattan(c, target), c) for c, d in dist.items() if c[2] == 0]
        if not exits:
            return float(_manhattan(current, target) + 2 * (current[2] + 1))
        return float(min(exits)[0] + 2)

    def _chain(
        self,
        cells: ExplorationMap,
        in_reach: Set[Index],
        targets: set[Index],
        reachable_free: set[Index],
    ) -> list[Index]:
        """The shortest chain of unknown, in-reach cells from the free space the tip can reach
        (or the near face) to a target, target excluded; empty when there is none."""
        parent: dict[Index, Index | None] = dict.fromkeys(sorted(targets))
        queue = deque(sorted(targets))
        while queue:
            cur = queue.popleft()
            touches_free = any(
                n in reachable_free and self.allows(n, cur) for n in self.grid.neighbours6(cur)
            )
            if (touches_free or (cur[2] == 0 and self.allows(None, cur))) and cur not in targets:
                chain = []
                c: Index | None = cur
                while c is not None and c not in targets:
                    chain.append(c)
                    c = parent[c]
                return chain
            for n in self.grid.neighbours6(cur):
                ok = n not in parent and cells.is_unknown(n) and n in in_reach
                if ok and self.allows(n, cur):  # n probed first, then cur from n
                    parent[n] = cur
                    queue.append(n)
        return []
