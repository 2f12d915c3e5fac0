"""The descent itself (see :mod:`hapex.runtime.prober`): leg by leg down the column's line, each
leg opening only the column's next cell to the stick, legs whose needs are known free blended,
the needs of the next legs explored on the way, and the descent from over the grid's top."""

from __future__ import annotations

import numpy as np

from hapex.core.boundary import speed_within_stop_m
from hapex.core.control import StopReason
from hapex.core.descent import Descent, ProbeReason
from hapex.core.grid import CellState, Index
from hapex.runtime.motion import Extension, MoveKind
from hapex.runtime.probe_answer import DescentOutcome, ProbeAnswer
from hapex.runtime.prober_base import ProberBase


class DescentMixin(ProberBase):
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
        ans = ProbeAnswer(
            chosen.at_m, None, res.reason, res.detail, plan.column, res.tip_m, line_m=plan.line_m
        )
        if res.reason is ProbeReason.CONTACT and res.tip_m is not None:
            ans.elevation_m = plan.elevation_m(res.tip_m[2])
            ans.tip_evident, ans.contact_cell = res.tip_evident, res.cell
        elif self.lowest_m != float("inf"):
            ans.lowest_m = self.lowest_m
        return ans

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

    def _lookahead(self, plan: Descent, h: int) -> frozenset[Index]:
        """What the legs from level ``h`` down need, ``lookahead_levels`` of them, as far as
        each is feasible and its column cell is not known to stop it."""
        out: set[Index] = set()
        for k in range(h, max(h - self.lookahead_levels, -1), -1):
            sw = plan.leg(self.sweeps, k)
            if not sw.feasible:
                break
            out |= sw.needed - plan.leg_open(k)
            below = plan.cell(k - 1) if k > 0 else None
            if below is not None and not self.map.is_unknown(below) and not self.map.is_free(below):
                break
        return frozenset(out)

    def _leg_ready(self, plan: Descent, h: int, passing: Index | None = None) -> bool:
        """Leg ``h``'s needs are all known free (``passing``: a cell the running move is about
        to classify free)."""
        sw = plan.leg(self.sweeps, h)
        needs = sw.needed - plan.leg_open(h) - ({passing} if passing else set())
        return sw.feasible and all(self.map.is_free(c) for c in needs)

    async def _to_level(self, plan: Descent, h: int) -> bool:
        """Bring the tip onto the line at level ``h`` (its cell is known free; above the grid,
        the tip is there already)."""
        if h >= plan.above_h:
            tip = self.rig.executor.tip_m()
            return float(np.linalg.norm(tip - np.asarray(plan.point(h)))) < 0.003
        cell = plan.cell(h)
        p = np.asarray(plan.point(h))
        ex = self.rig.executor
        # The sweeps the needs were planned with put the arm on the reach table's pose; the
        # arm's own pose (the roll about the stick is free) may bring the stick nearer a cell
        # boundary: a move to the line refused only by unknown cells explores them and is
        # checked again (the benchmark world under the overhang: the stick at 30 degrees down
        # grazed the unknown cell above, and the request went unanswered).
        for _try in range(3):
            if not await self._go_to_cell(cell):
                return False
            if float(np.linalg.norm(ex.tip_m() - p)) < 0.002:
                return True
            await self._reseat()
            chk = self._precheck(p, frozenset())
            if chk.ok:
                break
            unknown = frozenset(c for c in chk.blocking if self.map.is_unknown(c))
            if not chk.blocking or unknown != chk.blocking or not unknown <= self.in_reach:
                self.result.refusals.append(f"onto the line at {p[2]:.3f} m: {chk.detail}")
                return False
            await self.explore_needs(unknown, budget=self.start_budget)
            if any(not self.map.is_free(c) for c in unknown):
                self.result.refusals.append(f"onto the line at {p[2]:.3f} m: {chk.detail}")
                return False
        else:
            return False
        out = await self._line(p, self.transit_speed_mps, MoveKind.TRANSIT)
        self._check_abort(out)
        return out.reached

    def _may_touch(self, plan: Descent, h: int) -> object:
        """Which cells leg ``h`` may touch: known-free ones, and its open cell (the column's
        next cell) unless that is blocked or out of reach."""
        open_cells = {
            c
            for c in plan.leg_open(h)
            if self.map.state(c) in (CellState.UNKNOWN, CellState.OCCUPIED, CellState.FREE)
        }
        return lambda c: self.map.is_free(c) or c in open_cells

    async def _descend(self, plan: Descent) -> DescentOutcome:
        h = plan.start_h
        while True:
            self._check_stop_requests()
            sw = plan.leg(self.sweeps, h)
            needs = sw.needed - plan.leg_open(h)
            if not self._leg_ready(plan, h) and h < plan.above_h:
                unknown = frozenset(c for c in needs if self.map.is_unknown(c))
                if unknown:
                    await self.explore_needs(
                        unknown, self._lookahead(plan, h) - unknown, budget=self.start_budget
                    )
            if not await self._to_level(plan, h):
                return DescentOutcome(
                    ProbeReason.NO_SAFE_APPROACH,
                    f"could not bring the tip back onto the line at {plan.point(h)[2]:.3f} m",
                )
            # The lowest the tip has been on the line (not where it was meant to get to: a
            # request whose tip never got onto the line got no deeper than before).
            self.lowest_m = min(self.lowest_m, plan.point(h)[2])
            if self._leg_ready(plan, h):
                result = await self._leg_move(plan, h)
                if isinstance(result, DescentOutcome):
                    return result
                h = result
                if h < 0:
                    self.lowest_m = plan.point(-1)[2]
                    return DescentOutcome(
                        ProbeReason.NO_CONTACT,
                        f"no contact down to the grid's bottom (tip at {self.lowest_m:.3f} m)",
                    )
                continue
            # Only part of the leg can be made: go as low as the known-free space allows (the
            # terrain may be met before the stick would need more), then say why it stops.
            may = self._may_touch(plan, h)
            part = sw.safe_prefix(may)  # type: ignore[arg-type]
            if part is None or part[2] > plan.point(h)[2] - 0.002:
                return DescentOutcome(ProbeReason.NO_SAFE_DESCENT, self._why_not(plan, h, sw))
            result = await self._leg_move(plan, h, np.asarray(part))
            if isinstance(result, DescentOutcome):
                return result
            self.lowest_m = min(self.lowest_m, part[2])
            # Back up to the level, out of the column's next cell (still not known).
            await self._retract(np.asarray(plan.point(h)), plan.leg_open(h))
            return DescentOutcome(ProbeReason.NO_SAFE_DESCENT, self._why_not(plan, h, sw))

    def _why_not(self, plan: Descent, h: int, sw: object) -> str:
        """Why leg ``h`` cannot be made whole."""
        from hapex.core.sweep import Sweep

        assert isinstance(sw, Sweep)
        z = plan.point(h)[2]
        may = self._may_touch(plan, h)
        for p, cells in sw.steps:
            bad = sorted(c for c in cells if not may(c))  # type: ignore[operator]
            if bad:
                c = bad[0]
                return (
                    f"no contact down to {self.lowest_m:.3f} m; below {p[2]:.3f} m the stick or "
                    f"arm would cross {c}, which is {self.map.state(c).value}"
                )
        if not sw.feasible:
            return f"no contact down to {self.lowest_m:.3f} m; below, {sw.detail}"
        return f"no contact down to {self.lowest_m:.3f} m; the leg below {z:.3f} m is refused"

    def _descent_speed_mps(self, goal_m: np.ndarray) -> float:
        """The probe speed, or less where a contact stop along the leg would pass the
        overtravel budget (as a probe's speed profile caps its entry into a cell)."""
        ex = self.rig.executor
        q = ex.measured_q()
        u = np.asarray(goal_m, float) - ex.tip_m(q)
        n = float(np.linalg.norm(u))
        if n < 1e-9:
            return self.probe_speed_mps
        return speed_within_stop_m(
            self.rig.model.tip_jacobian(q),
            u / n,
            ex.stop_budget_m,
            ex.braking_accel_rad_s2(),
            ex.stop_delay_s,
            self.probe_speed_mps,
            proportional=ex.contact_brake_proportional,
        )

    def _passed(self, cell: Index) -> None:
        """The tip passed the centre of the column's ``cell`` without a contact: free, unless
        the map knows it occupied already (a box filling part of it, touched from the side:
        the line misses that part; the cell stays occupied and the tip's cell for transits is
        the last free one). Making it free raised a map conflict that ended the run (box
        family seed 2)."""
        if self.map.is_unknown(cell):
            self.classify(cell, CellState.FREE)
        if self.map.is_free(cell):
            self.current = cell

    async def _leg_move(
        self, plan: Descent, h: int, part_m: np.ndarray | None = None
    ) -> DescentOutcome | int:
        """One probe move down from level ``h``, extended down the column while the next legs'
        needs are known free (or, with ``part_m``, only that far down the leg). The level it
        came to rest at when it ended without contact (``-1``: the grid's bottom; ``h`` after
        a part of a leg)."""
        self.status.phase = "descent"
        target_h = h - 1
        open_cells = plan.leg_open(h)
        goal = np.asarray(plan.point(target_h)) if part_m is None else part_m
        chk = self._precheck(goal, open_cells)
        if not chk.ok:
            return DescentOutcome(
                ProbeReason.NO_SAFE_DESCENT,
                f"the leg below {plan.point(h)[2]:.3f} m is refused: {chk.detail}",
            )
        levels = [target_h]  # levels the move is heading for, in order

        def extend(_cur_m: np.ndarray) -> Extension | None:
            k = levels[-1]
            if part_m is not None:
                return None
            if not self.blend or k < 0 or not self._leg_ready(plan, k, plan.cell(k)):
                return None
            if k > 0:
                below = self.map.state(plan.cell(k - 1))
                if below is not CellState.UNKNOWN and below is not CellState.FREE:
                    return None
            levels.append(k - 1)
            return Extension(
                np.asarray(plan.point(k - 1)), frozenset({plan.cell(k)}) | plan.leg_open(k)
            )

        def on_passed(_p: np.ndarray) -> None:
            k = levels.pop(0)
            if k >= 0:
                self._passed(plan.cell(k))

        self._contact_kind = "descent"
        try:
            out = await self._line(
                goal,
                self._descent_speed_mps(goal),
                MoveKind.PROBE,
                open_cells,
                extend=extend,
                on_passed=on_passed,
            )
        finally:
            self._contact_kind = "probe"
        self.status.probes += 1
        last = levels[-1]
        if out.reached:
            if part_m is not None:
                return h
            if last >= 0:
                self._passed(plan.cell(last))
            return last
        # Stopped before the first level still ahead: the tip is in that level's cell (or the
        # cells further down the chain an extension opened), above it is the last level passed.
        first = levels[0]
        back = np.asarray(plan.point(first + 1)) if part_m is None else np.asarray(plan.point(h))
        target_cell = plan.cell(first) if first >= 0 else None
        leaving = frozenset(plan.cell(k) for k in levels if k >= 0)
        if out.contact is not None:
            self._contact_kind = "descent"
            self._record_contact(out, target_cell)
            self._contact_kind = "probe"
            tip = out.contact_tip_m
            # The stick's side may have touched instead of the tip: the cell is occupied only
            # once the contact is known to be the tip's (hapex.core.tip_evidence; the
            # directional prober confirms it with a second direction).
            evident = self.tip_evident(out.contact.lateral_n, out.contact.axial_n)
            if evident and target_cell is not None and self.map.is_unknown(target_cell):
                self.classify(target_cell, CellState.OCCUPIED)
            await self._retract(back, leaving)
            self.current = plan.cell(first + 1) if first + 1 < plan.above_h else None
            if tip is None:
                return DescentOutcome(ProbeReason.NO_SAFE_DESCENT, "contact without a tip position")
            t = (float(tip[0]), float(tip[1]), float(tip[2]))
            return DescentOutcome(
                ProbeReason.CONTACT, f"contact at {t[2]:.4f} m (tip)", t,
                tip_evident=evident, cell=target_cell,
            )  # fmt: skip
        self._check_abort(out)
        ev = out.stop
        await self._retract(back, leaving)
        self.current = plan.cell(first + 1) if first + 1 < plan.above_h else None
        if ev is not None and ev.reason is StopReason.COLLISION_PREDICTED:
            return DescentOutcome(ProbeReason.NO_SAFE_DESCENT, f"descent stopped: {ev.detail}")
        return DescentOutcome(
            ProbeReason.NO_SAFE_DESCENT,
            f"descent stopped: {ev.reason.value + ' ' + ev.detail if ev else 'not reached'}",
        )
