"""Answer a tactile request: explore only the free space a descent needs, then descend to touch.

For one request (a point ``(x, y)`` in the base frame):

1. the descent is planned (:mod:`hapex.core.descent`): a vertical line through the point from
   the column's highest cell in reach down to the grid's bottom;
2. the cells the tip needs to get to the start of that line, and each leg of the descent, are
   explored with the :class:`~hapex.core.need_planner.NeedPlanner` through the explorer's own
   probes and transits (collision-checked, nothing but the stick in unknown space, contact stop
   and retract): only what the next legs need (``lookahead_levels``), and nothing else;
3. the tip goes down the line at probe speed, each leg opening only the column's next cell to
   the stick; legs whose needs are already known free blend without stopping; when a leg needs
   cells not yet known, the arm leaves the column, explores them, and comes back;
4. a contact stops the arm; the elevation is read from the tip at the contact (one stick radius
   below it) and the arm backs out; the target cell is marked occupied once the contact is
   known to be the tip's (:mod:`hapex.core.tip_evidence`: by itself with the stick straight
   down, else when a second direction agrees, :mod:`hapex.runtime.probe_directions`).
   Reaching the grid's bottom without a contact is an answer too.

Every contact of the run is kept with its tip position (:class:`ContactPoint`).
"""

from __future__ import annotations

import time

from hapex.core.descent import Descent, ProbeReason, descent_candidates
from hapex.core.grid import CellState, Index
from hapex.runtime.explorer import ExploreAborted
from hapex.runtime.probe_answer import ContactPoint, ProbeAnswer
from hapex.runtime.prober_above import AboveMixin

__all__ = ["ContactPoint", "ProbeAnswer", "Prober"]


class Prober(AboveMixin):
    """Answer requests one after another (the modules: :mod:`hapex.runtime.probe_answer` the
    answers, :mod:`hapex.runtime.prober_base` the state and the moves between descents,
    :mod:`hapex.runtime.prober_descent` the descent, :mod:`hapex.runtime.prober_above`
    the descent from over the grid's top)."""

    # -- one request -----------------------------------------------------------------------
    async def answer(
        self,
        at_m: tuple[float, float],
        request: int | None = None,
        prefer: tuple[int, int] | None = None,
    ) -> ProbeAnswer:
        """Answer one request (``prefer``: the column to descend in, when it can take it)."""
        w0 = time.perf_counter()
        t0 = self.rig.clock.now_s()
        path0 = self.rig.executor.tool_path_m
        known0 = self.grid.cell_count - self.map.unknown_count
        contacts0 = len(self.contact_points)
        self._request = request
        ans = ProbeAnswer(at_m, None, ProbeReason.OUT_OF_REACH)
        try:
            ans = await self._answer(at_m, prefer)
            await self._to_centre()
        except ExploreAborted as e:
            ans = ProbeAnswer(at_m, None, ProbeReason.STOPPED, f"{e.reason.value}: {e.detail}")
            raise
        finally:
            ans.cells_explored = self.grid.cell_count - self.map.unknown_count - known0
            ans.contacts = len(self.contact_points) - contacts0
            ans.tool_path_m = self.rig.executor.tool_path_m - path0
            ans.sim_time_s = self.rig.clock.now_s() - t0
            ans.wall_time_s = time.perf_counter() - w0
            self.last_answer = ans
            self._request = None
        return ans

    def choose_descent(
        self, at_m: tuple[float, float], prefer: tuple[int, int] | None = None
    ) -> Descent | None:
        """The column (of those the point lies in or on the edge of) whose whole descent needs
        the fewest cells off the column (``prefer`` if it is one); None when none can take it."""
        options = descent_candidates(self.grid, at_m, self.in_reach, self.tip_radius_m)
        if not options:
            return None
        for c in options:
            if c.column == prefer:
                return c
        return min(options, key=lambda c: c.needs_estimate(self.sweeps, self.in_reach))

    def start_levels(self, plan: Descent) -> list[int]:
        """Where the descent may start, in the order tried: the column's lowest known-free cell
        when there is one; else every level in reach from the lowest up, skipping cells known
        not to be free. Low first: the terrain is met soonest, and a level the approach finds
        occupied (or cannot make) only sends the next try one level higher."""
        levels = plan.levels(self.in_reach)
        free = [h for h in levels if self.map.is_free(plan.cell(h))]
        if free:
            return [free[0]]
        return [h for h in levels if self.map.is_unknown(plan.cell(h))]

    def _blocks(self, cell: Index) -> bool:
        return self.map.state(cell) in (
            CellState.OCCUPIED, CellState.BLOCKED, CellState.OUT_OF_REACH
        )  # fmt: skip

    def _stuck_start(self, needed: frozenset[Index]) -> str:
        """Why a start whose move onto the line needs ``needed`` cannot be used: a cell of it
        known not free (the stick resting at the start cell's centre, or on its way to the
        line, in an occupied cell; box family seed 3 at (30, 30): every try then ended
        `could not bring the tip back onto the line`); '' when none is."""
        bad = sorted(c for c in needed if self._blocks(c))
        return (
            f"its move onto the line needs {bad[0]}, {self.map.state(bad[0]).value}" if bad else ""
        )

    async def _answer(
        self, at_m: tuple[float, float], prefer: tuple[int, int] | None = None
    ) -> ProbeAnswer:
        chosen = self.choose_descent(at_m, prefer)
        if chosen is None:
            return ProbeAnswer(
                at_m, None, ProbeReason.OUT_OF_REACH, "no cell of this column is in reach"
            )
        refused = self.descent_refusal()
        if refused is not None:
            return ProbeAnswer(at_m, None, ProbeReason.NO_SAFE_DESCENT, f"descent: {refused}")
        await self.get_ready()
        base = ProbeAnswer(at_m, None, ProbeReason.NO_SAFE_APPROACH, column=chosen.column)
        tried: list[str] = []
        levels_tried: set[int] = set()
        while True:
            # Again after every try: a try may have learned the column's cells (a start cell
            # occupied, or corrected when the stick touched something in it on the way onto
            # the line: the next level up is tried then).
            levels = [h for h in self.start_levels(chosen) if h not in levels_tried]
            if not levels and levels_tried:
                # The lowest free start could not be used: the levels above it, free or still
                # unknown (a start whose stick rests in a cell known occupied cannot be used at
                # this direction; one higher may).
                levels = [
                    h for h in chosen.levels(self.in_reach)
                    if h > max(levels_tried) and not self._blocks(chosen.cell(h))
                ]  # fmt: skip
            if not levels:
                break
            h = levels[0]
            levels_tried.add(h)
            plan = chosen.at_level(h)
            start = plan.start(self.sweeps)
            top = plan.cell(h)
            wanted = frozenset({top}) | start.needed
            stuck = self._stuck_start(start.needed - {top})
            missing = set() if stuck else await self.explore_needs(wanted, budget=self.start_budget)
            stuck = stuck or self._stuck_start(start.needed - {top})
            if not self.map.is_free(top) or stuck:
                why = stuck or self.map.state(top).value
                tried.append(f"{top} {why}")
                self.result.refusals.append(
                    f"descent start {top}: {why}; not known free: {sorted(missing)[:6]}"
                )
                continue
            self.lowest_m = float("inf")
            out = await self._descend(plan)
            assert out.reason is not None
            if out.reason is ProbeReason.NO_SAFE_APPROACH and not self.map.is_free(top):
                tried.append(f"{top} {self.map.state(top).value} (corrected on the approach)")
                continue
            return self._answer_of(at_m, plan, out)
        # No cell of the column could be reached free: from above the grid's top.
        above = await self._from_above(chosen)
        if above is not None:
            return above
        base.detail = "no start for the descent: " + (", ".join(tried) or "none left")
        return base
