"""Probes from above the grid: a top-row cell no probe from inside reaches (behind a wall, say)
is probed downwards from the point over it, outside the grid (taken as known free).

The tip goes there outside the grid only: out through the near face to the point in front of
the top-row cell of the target's column, up by one cell, and straight back over the top face.
Every line is checked before the arm moves (and one step ahead while it moves). When the cell
proves occupied (or the probe is refused) the tip comes back the same way to the front point;
when it is free the tip carries on inside, and leaves the grid, if the near face has no way out
at that direction, the way it came: over the top (:meth:`AboveMixin.leave_over_top`).
"""

from __future__ import annotations

import numpy as np

from hapex.core.approach import check_line
from hapex.core.grid import Index
from hapex.core.planners.base import Step, free_bfs, path_to
from hapex.core.probe_options import above_point
from hapex.runtime.explorer.entry import EntryMixin
from hapex.runtime.motion import MoveKind


class AboveMixin(EntryMixin):
    async def probe_from_above(self, target: Index) -> bool:
        """Probe the top-row cell ``target`` from the point above it; False when the tip could
        not get there (the reasons among the refusals), True once the probe was made."""
        if not self.map.is_unknown(target):
            return False
        front_cell = (target[0], self.grid.shape[1] - 1, 0)
        if self.current is not None and not await self.leave_grid(towards=front_cell):
            return False
        if not await self._go_to_front(front_cell):
            return False
        self.current = None
        front = self.front_point(front_cell)
        route = [
            front + np.array([0.0, 0.0, self.grid.cell_size_m]),
            above_point(self.grid, target),
        ]
        done = [front]
        for p in route:
            if not await self._outside_line(p, target):
                await self._back_along(done)
                return False
            done.append(p)
        await self._probe(target, route[-1], None)
        if self.current is None:
            # Occupied or refused: the tip is back above the cell; out the way it came.
            await self._back_along(done)
        return True

    async def leave_grid(self, towards: Index | None = None) -> bool:
        """Out of the grid through the near face (:meth:`EntryMixin.leave_grid`), else, where
        the space over the grid is known free, back over the top (:meth:`leave_over_top`)."""
        if await super().leave_grid(towards):
            return True
        return await self.leave_over_top()

    async def leave_over_top(self) -> bool:
        """Where the space over the grid is known free (``probe_rule.from_above``): through
        known-free cells to a top-row cell, up out of it to a point over the top face, over
        the top to the point above the near edge and down in front of the grid: the way a
        probe from above came in, back (a top-row cell behind a wall, say, whose way out
        through the wall's gap is refused at this direction). The way up is straight up to the
        point above the cell, else up to one over an edge or corner of its top face
        (:meth:`_over_top_routes`). Every line is checked before the arm moves; the first move
        starts only once all three passed. False if there is none."""
        rule = self.probe_rule
        if self.current is None or rule is None or not rule.from_above:
            return self.current is None
        top = self.grid.shape[1] - 1
        dist, parent = free_bfs(self.map, self.current)
        for _d, cell in sorted((d, i) for i, d in dist.items() if i[1] == top):
            q_cell = self.reach.q_of(cell)
            if q_cell is None:
                continue
            routes = self._over_top_routes(cell)
            route = next((r for r in routes if self._route_ok(q_cell, r, quiet=True)), None)
            if route is None:
                self._route_ok(q_cell, routes[0])  # the refusal of the way straight up, said
                continue
            path = path_to(parent, cell)
            if len(path) > 1 and not await self._transit_to(Step(target=cell, path=path)):
                return False
            self.current = cell
            done = [self.center(cell)]
            for p in route:
                out = await self._line(p, self.transit_speed_mps, MoveKind.TRANSIT)
                self._check_abort(out)
                if not out.reached:
                    self.result.refusals.append(f"leaving over the top from {cell} stopped")
                    await self._back_along([*done, p])
                    self.current = cell
                    return False
                done.append(p)
                self.current = None
            return True
        return False

    def _over_top_routes(self, cell: Index) -> list[list[np.ndarray]]:
        """The ways over the top from the top-row ``cell``: up to a point over its top face,
        over the top to the point above the near edge, down to the point in front of the
        grid. The point up is the one above the cell (:func:`above_point`) first, then, the
        line straight up refused (wall-gap seed 1: near a singularity 1.6 cm over the top
        face, behind the wall, where the transit along the row to a cell with a way up
        stopped on the wall's top), the points a quarter and half a cell over the top face's
        edges and corners, nearest first: the tip rises inside the cell's own column (the
        rest of the way is over the grid, known free)."""
        s = self.grid.cell_size_m
        c = self.center(cell)
        front = self.front_point((cell[0], self.grid.shape[1] - 1, 0))
        rest = [front + np.array([0.0, 0.0, s]), front]
        ups = [above_point(self.grid, cell)]
        for dz in (0.75, 1.0):
            for dx, dy in sorted(
                ((dx, dy) for dx in (0.0, -0.5, 0.5) for dy in (0.0, -0.5, 0.5)),
                key=lambda d: abs(d[0]) + abs(d[1]),
            ):
                u = c + s * np.array([dx, dy, dz])
                if not any(np.allclose(u, v) for v in ups):
                    ups.append(u)
        return [[u, *rest] for u in ups]

    def _route_ok(self, q_start: np.ndarray, route: list[np.ndarray], quiet: bool = False) -> bool:
        """Whether every line of ``route`` passes the checks before a move, from ``q_start``
        and each from the last one's end, nothing open."""
        model, scene = self.rig.model, self.rig.scene
        q = q_start
        for p in route:
            chk = check_line(model, scene, q, p, frozenset())
            if not chk.ok or chk.q_end is None:
                if not quiet:
                    self.result.refusals.append(f"leaving over the top refused: {chk.detail}")
                return False
            q = chk.q_end
        return True

    async def _outside_line(self, p_m: np.ndarray, target: Index) -> bool:
        chk = self._precheck(p_m, frozenset())
        if not chk.ok:
            self._defer(target, f"the way above the grid refused: {chk.detail}")
            return False
        out = await self._line(p_m, self.transit_speed_mps, MoveKind.TRANSIT)
        self._check_abort(out)
        if not out.reached:
            why = f"{out.stop.reason.value} {out.stop.detail}" if out.stop else ""
            self._defer(target, f"the way above the grid stopped: {why}")
        return out.reached

    async def _back_along(self, points: list[np.ndarray]) -> None:
        """From the last of ``points`` (where the tip is) back through the others in turn."""
        for p in reversed(points[:-1]):
            out = await self._line(p, self.transit_speed_mps, MoveKind.TRANSIT)
            self._check_abort(out)
            if not out.reached:
                self.result.refusals.append("the way back over the grid stopped")
                return
