"""The descent itself (see :mod:`hapex.runtime.prober`): leg by leg down the column's line, each
leg opening only the column's next cell to the stick, legs whose needs are known free blended,
the needs of the next legs explored on the way, and what it does once the cell the tip came
down to is no longer free."""

from __future__ import annotations

import numpy as np

from hapex.core.control import StopReason
from hapex.core.descent import Descent, ProbeReason
from hapex.core.grid import CellState, Index
from hapex.runtime.motion import Extension, MoveKind
from hapex.runtime.probe_answer import DescentOutcome, ProbeAnswer
from hapex.runtime.prober_fan import FanMixin


class DescentMixin(FanMixin):
    def _answer_of(
        self, at_m: tuple[float, float], plan: Descent, out: DescentOutcome
    ) -> ProbeAnswer:
        """The request's answer from how its descent down ``plan`` ended."""
        assert out.reason is not None
        ans = ProbeAnswer(
            at_m, None, out.reason, out.detail, plan.column, out.tip_m, line_m=plan.line_m
        )
        if out.reason is ProbeReason.CONTACT and out.tip_m is not None:
            ans.elevation_m = plan.elevation_m(out.tip_m[2])
            ans.tip_evident, ans.contact_cell = out.tip_evident, out.cell
        elif self.lowest_m != float("inf"):
            ans.lowest_m = self.lowest_m
        return ans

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

    def _level_lost(self, plan: Descent, h: int) -> bool:
        """The column's cell at level ``h``, which the tip came down to, is not free (now):
        occupied before the descent passed it (a box filling part of it, touched from the
        side), or corrected occupied by a touch since (the tip passed its centre with the
        tip's sphere under the threshold in a box top, a later short move pressed it: box
        family seed 21)."""
        return h < plan.above_h and h != plan.start_h and not self.map.is_free(plan.cell(h))

    async def _descend(self, plan: Descent) -> DescentOutcome:
        h = plan.start_h
        while True:
            self._check_stop_requests()
            if self._level_lost(plan, h):
                return await self._into_lost(plan, h)
            sw = plan.leg(self.sweeps, h)
            needs = sw.needed - plan.leg_open(h)
            if not self._leg_ready(plan, h) and h < plan.above_h:
                unknown = frozenset(c for c in needs if self.map.is_unknown(c))
                if unknown:
                    await self.explore_needs(
                        unknown, self._lookahead(plan, h) - unknown, budget=self.start_budget
                    )
                if self._level_lost(plan, h):
                    return await self._into_lost(plan, h)
            if not await self._to_level(plan, h):
                if self._level_lost(plan, h):
                    return await self._into_lost(plan, h)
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
            # Deeper where the stick alone would cross cells the sweeps prove free in part
            # (after a fan of sweeps beside the leg: hapex.runtime.prober_fan).
            crossed: frozenset[Index] = frozenset()
            fanned = await self.fan_prefix(plan, h, may, part)
            if fanned is not None:
                part = (float(fanned[0][0]), float(fanned[0][1]), float(fanned[0][2]))
                crossed = fanned[1]
            if part is None or part[2] > plan.point(h)[2] - 0.002:
                return DescentOutcome(ProbeReason.NO_SAFE_DESCENT, self._why_not(plan, h, sw))
            result = await self._leg_move(plan, h, np.asarray(part), crossed)
            if isinstance(result, DescentOutcome):
                return result
            self.lowest_m = min(self.lowest_m, part[2])
            if crossed and abs(part[2] - plan.point(h - 1)[2]) < 0.001:
                # The whole leg, by the sweeps: on at the next level.
                if h == 0:
                    return DescentOutcome(
                        ProbeReason.NO_CONTACT,
                        f"no contact down to the grid's bottom (tip at {part[2]:.3f} m)",
                    )
                self._passed(plan.cell(h - 1))
                h -= 1
                continue
            # Back up to the level, out of the column's next cell (still not known).
            await self._retract(np.asarray(plan.point(h)), plan.leg_open(h) | crossed)
            return DescentOutcome(ProbeReason.NO_SAFE_DESCENT, self._why_not(plan, h, sw))

    async def _into_lost(self, plan: Descent, h: int) -> DescentOutcome:
        """The descent once level ``h``'s cell is lost (:meth:`_level_lost`): never back into
        it as a cell to rest in (the tip resting on the line at level ``h`` inside a cell the
        map holds occupied refused every later move). Instead leg ``h + 1``, whose open cell
        it is, goes on down the line inside that cell, as far as the stick's sweep stays in
        known-free cells and that one (its bottom: the tip's sphere above the next cell), at
        probe speed with the contact stop: the terrain in the cell is met there by the tip
        on the line, a descent's contact as any other (the shift test and the other
        directions check it). Without a contact it ends ``no_safe_descent`` with the lowest
        tip reached."""
        up = h + 1
        cell = plan.cell(h)
        ex = self.rig.executor
        tip = ex.tip_m()
        top_z, low_z = plan.point(up)[2], plan.point(h)[2]
        on_line = (
            float(np.hypot(tip[0] - plan.line_m[0], tip[1] - plan.line_m[1])) < 0.002
            and low_z - 0.002 <= float(tip[2]) <= top_z + 0.002
        )
        back_free = up >= plan.above_h or self.map.is_free(plan.cell(up))
        if not on_line and (not back_free or not await self._to_level(plan, up)):
            return DescentOutcome(
                ProbeReason.NO_SAFE_APPROACH,
                f"{cell} became {self.map.state(cell).value} under the tip; could not bring "
                f"the tip back onto the line at {top_z:.3f} m",
            )
        s = self.grid.cell_size_m
        bottom = self.grid.center_m(cell)[2] - s / 2 + self.tip_radius_m + 0.001
        deep = (plan.line_m[0], plan.line_m[1], bottom)
        seed = plan.cell(min(up, plan.above_h - 1))
        sw = self.sweeps.line(seed, plan.point(up), deep, plan.leg_open(up))
        part = sw.safe_prefix(self._may_touch(plan, up))  # type: ignore[arg-type]
        now_z = float(ex.tip_m()[2])
        why = (
            f"no contact down to {min(self.lowest_m, now_z):.3f} m; {cell} is "
            f"{self.map.state(cell).value} (the tip goes no further into it than the free "
            "cells let the stick follow)"
        )
        if part is None or part[2] > now_z - 0.002:
            if now_z < top_z - 0.002:  # out of the lost cell, up the line it came down
                await self._retract(np.asarray(plan.point(up)), frozenset({cell}))
                self.current = plan.cell(up) if up < plan.above_h else None
            return DescentOutcome(ProbeReason.NO_SAFE_DESCENT, why)
        result = await self._leg_move(plan, up, np.asarray(part))
        if isinstance(result, DescentOutcome):
            return result
        self.lowest_m = min(self.lowest_m, part[2])
        await self._retract(np.asarray(plan.point(up)), plan.leg_open(up))
        self.current = plan.cell(up) if up < plan.above_h else None
        return DescentOutcome(
            ProbeReason.NO_SAFE_DESCENT,
            f"no contact down to {self.lowest_m:.3f} m; {cell} is {self.map.state(cell).value}",
        )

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
        self,
        plan: Descent,
        h: int,
        part_m: np.ndarray | None = None,
        crossed: frozenset[Index] = frozenset(),
    ) -> DescentOutcome | int:
        """One probe move down from level ``h``, extended down the column while the next legs'
        needs are known free (or, with ``part_m``, only that far down the leg). The level it
        came to rest at when it ended without contact (``-1``: the grid's bottom; ``h`` after
        a part of a leg)."""
        self.status.phase = "descent"
        target_h = h - 1
        # ``crossed``: cells the stick alone crosses where the sweeps cover it (a part leg).
        open_cells = plan.leg_open(h) | crossed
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
        leaving = frozenset(plan.cell(k) for k in levels if k >= 0) | crossed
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
