"""The descent from half a cell above the grid's top (see :mod:`hapex.runtime.prober` and
:class:`hapex.core.descent.Descent`): for a column no cell of which can be reached free (a box
reaching into the top layer), the tip leaves the grid, goes over its top and down the line."""

from __future__ import annotations

import numpy as np

from hapex.core.descent import Descent
from hapex.runtime.motion import MoveKind
from hapex.runtime.probe_answer import ProbeAnswer
from hapex.runtime.prober_descent import DescentMixin


class AboveMixin(DescentMixin):
    async def _from_above(self, chosen: Descent) -> ProbeAnswer | None:
        """The descent from half a cell above the grid's top (see :class:`Descent`): the tip
        leaves the grid, goes to the front of the column's top-layer cell, up over the grid's
        top and along it to the line; None when that cannot be made."""
        plan = chosen.at_level(chosen.above_h)
        top = plan.cell(plan.above_h - 1)
        if top not in self.in_reach or self.map.is_free(top):
            return None
        sw = plan.leg(self.sweeps, plan.above_h)
        if not sw.feasible:
            return None
        unknown = frozenset(c for c in sw.needed - plan.leg_open(plan.above_h)
                            if self.map.is_unknown(c))  # fmt: skip
        if unknown:
            await self.explore_needs(unknown, budget=self.start_budget)
        if self.current is not None and not await self.leave_grid():
            return None
        self.current = None
        front_cell = (plan.column[0], plan.above_h - 1, 0)
        if front_cell not in self.in_reach or not await self._go_to_front(front_cell):
            return None
        lift = np.array([0.0, 0.0, self.grid.cell_size_m])
        way = [np.asarray(self.front_point(front_cell))]  # the points reached, to go back by
        over = way[0] + lift
        for p in (over, np.asarray(plan.point(plan.above_h))):
            chk = self._precheck(p, frozenset())
            if not chk.ok:
                self.result.refusals.append(f"over the grid's top to {plan.column}: {chk.detail}")
                await self._back_over_the_top(way)
                return None
            self.status.phase = "over the grid's top"
            out = await self._line(p, self.transit_speed_mps, MoveKind.TRANSIT)
            self._check_abort(out)
            if not out.reached:
                await self._back_over_the_top(way)
                return None
            way.append(p)
        self.lowest_m = float("inf")
        res = await self._descend(plan)
        assert res.reason is not None
        if self.current is None:
            # Still over the grid's top: back the way it came, to the front of the grid, where
            # the next move (a turn of the tool, an entry) starts from.
            await self._back_over_the_top(way)
        return self._answer_of(chosen.at_m, plan, res)

    async def _back_over_the_top(self, way: list[np.ndarray]) -> None:
        """From over the grid's top back along ``way`` (the points the tip came by, the front
        of the grid first), each line checked; stops where one is refused."""
        self.status.phase = "back over the grid's top"
        for p in reversed(way):
            if float(np.linalg.norm(self.rig.executor.tip_m() - p)) < 0.002:
                continue
            chk = self._precheck(p, frozenset())
            if not chk.ok:
                self.result.refusals.append(f"back over the grid's top: {chk.detail}")
                return
            out = await self._line(p, self.transit_speed_mps, MoveKind.TRANSIT)
            self._check_abort(out)
            if not out.reached:
                return
