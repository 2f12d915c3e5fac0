"""Probes from above the grid: a top-row cell no probe from inside reaches (behind a wall, say)
is probed downwards from the point over it, outside the grid (taken as known free).

The tip goes there outside the grid only: out through the near face to the point in front of
the top-row cell of the target's column, up by one cell, and straight back over the top face.
Every line is checked before the arm moves (and one step ahead while it moves). When the cell
proves occupied (or the probe is refused) the tip comes back the same way to the front point.
"""

from __future__ import annotations

import numpy as np

from hapex.core.grid import Index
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
