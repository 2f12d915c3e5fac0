"""Whether the tool can get to a launch: the oracles' test that a probe from a cell of the grid
at a direction is one a run could make (simulated worlds; benchmarks and tests, never the
runtime). Pure and synchronous.

The oracles (:mod:`hapex.core.oracle`) count a probe from a free cell at a direction when its
pose there is clear and its line passes; they did not ask whether the tool can be brought to
that cell at that direction. Pillars family seed 11 (a new seed, TENTH): the probe of (4, 1, 3)
at (35, 60) from (4, 2, 3), a cell in the far corner behind a pillar. With the world known,
(4, 2, 3) at (35, 60) is reached by no line (its one free neighbour's pose at that direction
collides), not from above (no clear pose there), and the only directions the tool gets to it at,
(50, +-30), turn to (35, 60) neither straight nor pivoting about the tip: the stick sweeps
through the pillar's cell (4, 2, 2). No run can make that probe; both oracles counted it.

A launch state is a cell with a direction (its reach-table pose clear). :class:`LaunchReach`
takes one as reachable when, in the space it is given (the oracles': the true free cells):

1. the entries and lines reach it: from outside the grid (the point in front of a nearest-layer
   cell, or above a top-row one, where the rule allows probes from above), its pose clear and
   the line into the cell checked, then from cell to face-neighbour cell at that direction,
   each line checked (:func:`hapex.core.approach.check_line`, nothing open); or
2. a turn of the tool reaches a state of its line-connected set at that direction: at one of
   its cells, from the clear pose at any other direction, the straight joint path
   (:func:`hapex.core.approach.check_joint_path`) or a pivot with the tip held
   (:func:`hapex.core.pivot_turn.pivot_legs`).

(2) does not ask whether the state the turn starts from is itself reachable: the test errs on
the side of counting (an oracle kinder to the run than this would hide misses; one harsher is
not what it measures), and it needs no closure over every turn of every cell (the benchmark
world's 600 cells at 17 directions). What it does not model, a run does not make either: a
turn with the tip moving, an arm pose other than the reach table's.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Collection, Sequence

import numpy as np

from hapex.core.approach import check_joint_path, check_line
from hapex.core.collision import CollisionScene
from hapex.core.grid import GridSpec, Index
from hapex.core.pivot_turn import pivot_legs
from hapex.core.probe_options import (
    DirectionTable,
    ProbeRule,
    above_point,
    front_point,
    outside_configuration,
    pose_clear,
)

# (cell, direction index)
State = tuple[Index, int]


class LaunchReach:
    """Which launch states the tool can get to (see the module) in ``scene`` with ``free`` the
    cells it may move through; answers computed as asked and kept."""

    def __init__(
        self,
        tables: Sequence[DirectionTable],
        scene: CollisionScene,
        grid: GridSpec,
        free: Collection[Index],
        rule: ProbeRule,
    ) -> None:
        self.tables, self.scene, self.grid, self.rule = tables, scene, grid, rule
        self.free = frozenset(free)
        self._q: dict[State, np.ndarray | None] = {}
        self._lined: set[State] | None = None  # (1): entries and lines
        self._turned: dict[State, bool] = {}  # (2), per state, through its line-connected set

    def q(self, s: State) -> np.ndarray | None:
        """The reach table's pose of the state, when it is clear."""
        if s not in self._q:
            cell, k = s
            q = self.tables[k].reach.q_of(cell) if cell in self.free else None
            ok = q is not None and pose_clear(self.scene, self.tables[k].model, np.asarray(q))
            self._q[s] = np.asarray(q, dtype=float) if ok else None
        return self._q[s]

    def reachable(self, k: int, cell: Index) -> bool:
        """Whether the tool can get to ``cell`` at direction ``k`` (see the module)."""
        s = (cell, k)
        if self.q(s) is None:
            return False
        if s in self.lined():
            return True
        if s not in self._turned:
            group = self._connected(s)
            ok = any(self._turned_into(t) for t in sorted(group))
            for t in group:
                self._turned[t] = ok
        return self._turned[s]

    def _center(self, cell: Index) -> np.ndarray:
        return np.asarray(self.grid.center_m(cell), dtype=float)

    def _line(self, a: State, b: Index) -> bool:
        """The line at ``a``'s direction from ``a``'s cell into the neighbour ``b``."""
        q, qb = self.q(a), self.q((b, a[1]))
        if q is None or qb is None:
            return False
        return check_line(self.tables[a[1]].model, self.scene, q, self._center(b), ()).ok

    def _entered(self, s: State) -> bool:
        cell, k = s
        table = self.tables[k]
        points = []
        if cell[2] == 0:
            points.append(front_point(self.grid, cell))
        if self.rule.from_above and cell[1] == self.grid.shape[1] - 1:
            points.append(above_point(self.grid, cell))
        for p in points:
            q_out = outside_configuration(table.model, self.scene, table.reach, cell, p)
            if (
                q_out is not None
                and check_line(table.model, self.scene, q_out, self._center(cell), ()).ok
            ):
                return True
        return False

    def lined(self) -> set[State]:
        """Every state (1) reaches: the entries, then the lines from them."""
        if self._lined is None:
            seen = {
                (c, k)
                for k in range(len(self.tables))
                for c in sorted(self.free)
                if self.q((c, k)) is not None and self._entered((c, k))
            }
            queue = deque(sorted(seen))
            while queue:
                s = queue.popleft()
                for n in self.grid.neighbours6(s[0]):
                    t = (n, s[1])
                    if t not in seen and self._line(s, n):
                        seen.add(t)
                        queue.append(t)
            self._lined = seen
        return self._lined

    def _connected(self, s: State) -> set[State]:
        """The states lines at ``s``'s direction connect ``s`` with (both ways checked)."""
        group = {s}
        queue = deque([s])
        while queue:
            a = queue.popleft()
            for n in self.grid.neighbours6(a[0]):
                b = (n, a[1])
                if b not in group and self._line(a, n) and self._line(b, a[0]):
                    group.add(b)
                    queue.append(b)
        return group

    def _turned_into(self, s: State) -> bool:
        """A turn at ``s``'s cell from the clear pose at another direction to ``s``'s."""
        cell, k = s
        q_k = self.q(s)
        assert q_k is not None
        model = self.tables[k].model
        for j in range(len(self.tables)):
            q_j = self.q((cell, j))
            if j == k or q_j is None:
                continue
            if check_joint_path(model, self.scene, q_j, q_k).ok:
                return True
            if pivot_legs(model, self.scene, q_j, q_k, self._center(cell)) is not None:
                return True
        return False
