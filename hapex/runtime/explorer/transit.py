"""Transits: the stick follows the planner's path through known-free cells, merged into
straight segments, at transit speed."""

from __future__ import annotations

from hapex.core.approach import check_line, planned_start
from hapex.core.control import StopReason
from hapex.core.planners.base import Step
from hapex.core.transit_shortcut import farthest_corner
from hapex.runtime.explorer.retract import RetractMixin
from hapex.runtime.motion import MoveKind

# How near the stick may be to a cell not known free at a transit's start for the retract back
# there to open that cell to it (a tenth of the stop's overtravel budget).
RETRACT_GRAZE_M = 0.0005
# How near a cell a transit stopped by a predicted stick collision may have brought the stick:
# a control step at transit speed (0.2 m/s x 20 ms = 4 mm), and a millimetre.
PREDICTION_REACH_M = 0.005


class TransitMixin(RetractMixin):
    async def _transit_to(self, step: Step) -> bool:
        """Follow the step's free path; False (and the target deferred) if a segment is refused."""
        if not step.is_transit:
            return True
        self.status.phase = "transit"
        self.result.transits += 1
        # The segments' corners; from each corner reached, straight on to the farthest later
        # corner whose line passes the same check (hapex.core.transit_shortcut).
        corners = [step.segments[0][0], *(b for _a, b in step.segments)] if step.segments else []
        i = 0
        if corners and self.current is not None and corners[0] != self.current:
            # A path planned from a cell the tip has left: its lines would start elsewhere
            # than planned and a stopped segment's retract would head for a corner the tip
            # never was at.
            self._defer(
                step.target, f"transit from {corners[0]} refused: the tip is in {self.current}"
            )
            return False

        def line_ok(j: int) -> bool:
            return self._precheck(self.center(corners[i + j]), frozenset()).ok

        while i < len(corners) - 1:
            k = farthest_corner(len(corners) - 1 - i, line_ok)
            a, b = corners[i], corners[i + k]
            target = self.center(b)
            chk = await self._settled_precheck(target, frozenset()) if k == 1 else None
            if chk is not None and not chk.ok:
                self.refused_segments[(a, b)] = self._change_count
                self._defer(step.target, f"transit {a}->{b} refused: {chk.detail}")
                return False
            # What the stick grazes where the segment starts: the retract back there follows
            # the line it came by, but not to the tenth of a millimetre (the stick's axis
            # tracks within a fraction of a degree), and a stick tangent to an occupied cell
            # at the start was refused on the way back (box family seed 6, a transit stopped
            # 5 cm on: "retract did not get back: tool_stick with cell (4, 1, 2)", exit 4).
            grazed = self._stick_cells_now(RETRACT_GRAZE_M)
            out = await self._line(target, self.transit_speed_mps, MoveKind.TRANSIT)
            for c, d in zip(corners[i : i + k], corners[i + 1 : i + k + 1], strict=True):
                self.result.transit_cells += sum(abs(x - y) for x, y in zip(c, d, strict=True))
            i += k
            if out.contact is not None:
                # A stick touch in known-free space (a sliver of a cell off its probe line):
                # recorded, the cell corrected, backed out by _line
                # (hapex.runtime.transit_touch); the caller re-plans.
                return False
            self._check_abort(out)
            if not out.reached:
                self._defer(
                    step.target, f"transit {a}->{b} stopped: {out.stop.detail if out.stop else ''}"
                )
                if out.stop is not None and out.stop.reason is StopReason.COLLISION_PREDICTED:
                    # Stopped a step before the stick would have met a cell not known free:
                    # the way back may graze it as the way out nearly did (the benchmark
                    # world's request under the overhang, a transit at 0.42 m stopped on cell
                    # (1, 8, 4); its retract was refused 4.6 mm back on the same cell, exit 4).
                    grazed |= self._stick_cells_now(PREDICTION_REACH_M)
                await self._retract(self.center(a), grazed)
                return False
            self.current = b
        return True

    def transit_refused_again(self, step: Step) -> str | None:
        """Why :meth:`_transit_to` would stop ``step``'s transit at a corner whose segment on
        was already refused from there with the map as it is now, walked through before the
        arm moves; None when it would not (or the segment was not refused before). The walk:
        the same corners and farthest-corner lines the transit asks, each checked as planned
        (from the lattice point where the arm rests, then from each line's end
        configuration). A refusal of the walk counts only where the transit itself was
        refused on that very segment before (its own checks, from where the arm rested there),
        so a walk more pessimistic than the arm (its configurations at the corners are the
        checks', not the arm's) loses nothing. So a way out of the grid is not flown to a
        corner to be refused there again (the benchmark world's direction group 4: the tip went
        back and forth between (9, 0..2, 4) for each of the near face's ~100 exits, every one
        refused near the same singularity, about a second each, round after round)."""
        if not step.is_transit or not step.segments:
            return None
        corners = [step.segments[0][0], *(b for _a, b in step.segments)]
        model, scene = self.rig.model, self.rig.scene
        q = planned_start(model, self.grid, self.rig.executor.measured_q())
        i = 0
        while i < len(corners) - 1:
            start = q

            def line(j: int, start=start, i=i):  # type: ignore[no-untyped-def]
                return check_line(model, scene, start, self.center(corners[i + j]), frozenset())

            k = farthest_corner(len(corners) - 1 - i, lambda j: bool(line(j).ok))
            chk = line(k)
            if not chk.ok or chk.q_end is None:
                a, b = corners[i], corners[i + k]
                if self.refused_segments.get((a, b)) != self._change_count:
                    return None
                return f"transit {a}->{b} refused: {chk.detail} (as before, the map unchanged)"
            q, i = chk.q_end, i + k
        return None
