"""The stick's direction for each request of ``hapex probe``: one :class:`Prober` per candidate
direction (issue 10's :func:`hapex.runtime.direction_setup.direction_passes`), all on one map.

The stick trails behind its tip, and where it trails depends on its direction: each direction
needs other cells known free for the same descent, and gets the tip to a different depth when
the cells around the column are occupied (a box top in the upper part of a cell, with the box
filling the cells behind it: a stick tilted 50 degrees down leaves the column above the
neighbours' cells where one tilted 15 degrees enters them). For each request:

1. the profile's own direction goes first when it reaches the column; the others are ranked
   by what their whole descent still needs (:func:`descent_cost`: the cells of its legs not
   known free, and a turn of the tool when it is not the current direction);
2. when the answer is ``no_safe_descent`` or ``no_safe_approach`` (the stick would cross space
   that is occupied or cannot be made free), the map now knows the cells that stopped it: the
   direction whose stick gets deepest with what is known (:func:`reachable_depth_m`) is tried
   next, while one may get deeper than the tip went at any direction tried (up to
   ``max_tries``, every direction by default).

Switching direction takes the tip out of the grid through known-free cells and turns the tool
in the free space in front of it (the explorer's own moves, the joint path checked).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hapex.core.descent import Descent, ProbeReason, descent_candidates
from hapex.core.directions import angle_deg
from hapex.core.grid import CellState, GridSpec, Index
from hapex.core.kinematics import ArmModel
from hapex.core.map import Classification, ExplorationMap
from hapex.core.sweep import SweepCache
from hapex.core.tip_evidence import Observation, TipEvidence, is_shift, shift_lines, shift_m
from hapex.runtime.explorer import ExploreResult, Observer
from hapex.runtime.passes import Pass, merge_results, use_orientation
from hapex.runtime.probe_settle import (
    RETRY,
    TOTALS,
    add_totals,
    observation,
    settle,
    unconfirm,
)
from hapex.runtime.probe_turn import turn_in_place
from hapex.runtime.prober import ContactPoint, ProbeAnswer, Prober
from hapex.runtime.rig import Rig

# What a turn of the tool costs against cells to explore: leaving the grid, the joint move in
# front of it and coming back in are about the arm path of four probes.
TURN_COST_CELLS = 4.0


def descent_cost(
    plan: Descent, sweeps: SweepCache, cells: ExplorationMap, in_reach: frozenset[Index]
) -> float:
    """Cells not known free that the whole descent (from the column's top in reach to the
    grid's bottom) needs, its column's cells included; legs below one that needs a cell known
    not to be free (or that cannot be followed) are not counted."""
    need: set[Index] = set()
    for h in reversed(plan.levels(in_reach)):
        need.add(plan.cell(h))
        sw = plan.leg(sweeps, h)
        legs = sw.needed - plan.leg_open(h)
        if not sw.feasible or any(_blocks(cells, c) for c in legs):
            break
        need |= legs
        below = plan.cell(h - 1) if h > 0 else None
        if below is not None and _blocks(cells, below):
            break
    return float(sum(1 for c in need if not cells.is_free(c)))


def reachable_depth_m(
    plan: Descent, sweeps: SweepCache, cells: ExplorationMap, in_reach: frozenset[Index]
) -> float:
    """The lowest tip height the descent could get to with what is known: from the highest
    usable level of the column down (from above the grid when its top cell is not known free),
    every cell its legs' sweeps touch free or unknown, but for the cell each leg opens (the
    column's next one). ``inf`` when no level is usable."""
    levels = set(plan.levels(in_reach))
    top = plan.above_h - 1
    free = sorted(h for h in levels if cells.is_free(plan.cell(h)))
    if free:
        # The prober starts at the column's lowest known-free cell (Prober.start_levels), never
        # from above then: counting the unknown cells above it as a way down from over the
        # grid's top ranked a direction first that could not use it (the benchmark world's
        # request under the overhang).
        order = sorted((h for h in levels if h <= free[0]), reverse=True)
    else:
        # From above the grid when the column's top cell is not known free
        # (Prober._from_above).
        above = [plan.above_h] if top in levels else []
        order = above + sorted(levels, reverse=True)
    lowest = float("inf")
    for h in order:
        if h < plan.above_h and _blocks(cells, plan.cell(h)):
            if lowest != float("inf"):
                return lowest  # the terrain (or an obstacle) in the column
            continue  # an overhang above: the descent starts below it
        lowest = min(lowest, plan.point(h)[2])
        sw = plan.leg(sweeps, h)
        opened = plan.leg_open(h)
        for p, touched in sw.steps:
            if any(c not in opened and _blocks(cells, c) for c in touched):
                return lowest
            lowest = min(lowest, p[2])
        if not sw.feasible or (h > 0 and h - 1 not in levels):
            return lowest
        if opened and _blocks(cells, next(iter(opened))):
            return lowest  # the terrain: the column's next cell is known occupied
    return lowest


def direction_deg(model: ArmModel) -> tuple[float, float]:
    """``(pitch_deg, yaw_deg)`` of a model's stick direction (as ``[tool]``: pitch > 0 down,
    yaw > 0 left)."""
    ax = model.exploring_rotation()[:, 2]
    pitch = math.degrees(math.asin(max(-1.0, min(1.0, -float(ax[2])))))
    yaw = math.degrees(math.atan2(float(ax[1]), float(ax[0])))
    return (round(pitch, 1), round(yaw, 1))


def _blocks(cells: ExplorationMap, c: Index) -> bool:
    return cells.state(c) in (CellState.OCCUPIED, CellState.BLOCKED, CellState.OUT_OF_REACH)


@dataclass(frozen=True)
class Choice:
    direction: int
    descent: Descent


class DirectionalProber:
    """Answer requests, each with the stick direction that needs least (see module doc)."""

    def __init__(
        self,
        rig: Rig,
        grid: GridSpec,
        passes: list[Pass],
        cells: ExplorationMap,
        journal: Callable[[Classification], None] | None = None,
        observer: Observer | None = None,
        lookahead_levels: int = 2,
        max_tries: int | None = None,
    ) -> None:
        self.rig = rig
        self.grid = grid
        self.passes = passes
        self.map = cells
        # Every direction, while one is left whose stick may get deeper than any before
        # (three tries left a top in front of a taller box unanswered: BENCHMARKS.md 6b).
        self.max_tries = max(1, len(passes) if max_tries is None else max_tries)
        reach_all = frozenset().union(*(p.in_reach for p in passes))
        self.contact_points: list[ContactPoint] = []
        touches: list[tuple[float, ...]] = []  # the run's transit touches, every direction's
        self.probers: list[Prober] = []
        for p in passes:
            pr = Prober(
                rig, grid, None, p.reach, cells=cells, journal=journal, observer=observer,
                final=False, reachable_later=reach_all, lookahead_levels=lookahead_levels,
                model=p.model,
            )  # fmt: skip
            pr.contact_points = self.contact_points  # one list for the run
            pr.transit_touches = touches
            pr.enter_mid_face = True  # after a turn, the front of the near face's middle first
            self.probers.append(pr)
        # Per direction: how many of the six grid-axis steps the probe rule allows there (the
        # need planner probes along those only), and how far it is from the profile's.
        axes = [np.asarray(p.model.exploring_rotation()[:, 2]) for p in passes]
        steps = [np.array(v, float) for v in np.vstack([np.eye(3), -np.eye(3)])]
        self.rule_steps = [
            sum(1 for v in steps if pr.probe_rule is None or pr.probe_rule.allows(a, v))
            for pr, a in zip(self.probers, axes, strict=True)
        ]
        self.off_profile_deg = [angle_deg(axes[0], a) for a in axes]
        self.current = 0  # the direction the rig is set to
        self.directions_used: list[int] = []
        self.turns = 0

    @property
    def tip_radius_m(self) -> float:
        return self.probers[0].tip_radius_m

    @property
    def result(self) -> ExploreResult:
        return merge_results(self.map, [p.result for p in self.probers])

    def choices(self, at_m: tuple[float, float]) -> list[Choice]:
        """Every (direction, column) that can answer ``at_m``, in the order to try them."""
        out: list[Choice] = []
        for k, pr in enumerate(self.probers):
            if pr.descent_refusal() is not None:
                continue  # the probe rule refuses a probe straight down at this direction
            for plan in descent_candidates(self.grid, at_m, pr.in_reach, self.tip_radius_m):
                out.append(Choice(k, plan))

        # First the directions where the probe rule allows probes along every grid axis (at
        # the profile's, 15 degrees down, 30 left, it refuses those along the grid's depth:
        # no entry from the front), of those the nearest to the profile's: ranked by cost
        # alone, a steep direction went first on the 10x10x6 grid's middle over empty floor,
        # and its approach from the near face used 90 cells without a start (BENCHMARKS.md
        # 6b); the others answer what the first cannot (answer()'s retries).
        # The cost (sweeps along every leg: inverse kinematics) only where it decides.
        def rank(c: Choice) -> tuple[float, float]:
            return (-self.rule_steps[c.direction], round(self.off_profile_deg[c.direction], 3))

        first = min((rank(c) for c in out), default=None)
        return sorted(
            out,
            key=lambda c: (
                *rank(c),
                self._cost(c.direction, c.descent) if rank(c) == first else 0.0,
                c.direction,
            ),
        )

    def _cost(self, k: int, plan: Descent) -> float:
        """What direction ``k``'s descent costs (:func:`descent_cost`, and a turn of the
        tool)."""
        pr = self.probers[k]
        cost = descent_cost(plan, pr.sweeps, self.map, pr.in_reach)
        return cost + (TURN_COST_CELLS if k != self.current else 0.0)

    def _deeper(self, at_m: tuple[float, float], than_m: float, tried: set[int]) -> Choice | None:
        """The untried direction whose stick gets deepest with what is known, if deeper than
        ``than_m`` (by 2 mm)."""
        best: tuple[float, float, Choice] | None = None
        for c in self.choices(at_m):
            if c.direction in tried:
                continue
            pr = self.probers[c.direction]
            z = reachable_depth_m(c.descent, pr.sweeps, self.map, pr.in_reach)
            if z < than_m - 0.002 and (best is None or z <= best[0]):
                cost = self._cost(c.direction, c.descent)
                if best is None or (z, cost) < best[:2]:
                    best = (z, cost, c)
        return best[2] if best else None

    async def _use(self, k: int) -> bool:
        """Make ``k`` the rig's direction, the tip taken out of the grid first."""
        if k == self.current:
            return True
        cur = self.probers[self.current]
        if cur.current is not None and not await cur.leave_grid():
            cur.result.refusals.append("could not leave the grid to turn the tool")
            return False
        # The tool turns in the free space in front of the middle of the grid's near face (from
        # home, a joint move to another direction's pose would sweep the stick through the
        # grid's near cells).
        await cur.get_ready()
        # Turned in place, the tip held in front of the grid (probe_turn); failing that, the
        # new direction's first move is a joint move, checked the whole way.
        if not await turn_in_place(cur, self.passes[k].model):
            use_orientation(self.rig, self.passes[k].model)
        self.probers[k].current = None
        self.current = k
        self.turns += 1
        return True

    async def answer(self, at_m: tuple[float, float], request: int | None = None) -> ProbeAnswer:
        """Answer one request: directions tried in turn (see the module doc) until one answers
        without a contact, or a contact is known to be the tip's (:mod:`hapex.core.
        tip_evidence`: by itself with the stick straight down, by the same stick a little
        further back or forward (:meth:`_shift_test`), or when another direction's contact
        agrees that could not share a side contact with it). A contact nothing could check is
        no elevation: ``unconfirmed_contact``, its height the bound ``lowest_m``."""
        choices = self.choices(at_m)
        if not choices:
            return ProbeAnswer(
                at_m, None, ProbeReason.OUT_OF_REACH, "no cell of this column is in reach"
            )
        tried: set[int] = set()
        total = ProbeAnswer(at_m, None, ProbeReason.OUT_OF_REACH)
        evidence = TipEvidence(tip_radius_m=self.tip_radius_m)
        answers: list[tuple[ProbeAnswer, Observation | None, int | None]] = []
        nxt: Choice | None = choices[0]
        while nxt is not None and len(tried) < self.max_tries:
            tried.add(nxt.direction)
            if not await self._use(nxt.direction):
                # The tool cannot turn from where the tip is (the grid cannot be left at the
                # current direction): the request goes on at the current direction, if it can
                # take it (box family seed 7: after a confirmation inside the grid, the three
                # requests left were answered "could not turn the tool", 0 cells explored).
                nxt = next(
                    (c for c in self.choices(at_m)
                     if c.direction == self.current and c.direction not in tried), None,
                )  # fmt: skip
                if nxt is None:
                    break
                tried.add(nxt.direction)
            pr = self.probers[nxt.direction]
            refusals0, points0 = len(pr.result.refusals), len(self.contact_points)
            ans = await pr.answer(at_m, request, prefer=nxt.descent.column)
            ans.direction_deg = direction_deg(self.passes[nxt.direction].model)
            self.directions_used.append(nxt.direction)
            total.attempts.append(
                {"direction_deg": list(ans.direction_deg), "reason": ans.reason.value,
                 "lowest_m": ans.lowest_m, "cells_explored": ans.cells_explored,
                 "detail": ans.detail, "refusals": pr.result.refusals[refusals0:][-4:]}
            )  # fmt: skip
            add_totals(total, ans)
            obs = observation(nxt.direction, ans, pr.lowest_m, pr.axis)
            point = next(
                (i for i in range(len(self.contact_points) - 1, points0 - 1, -1)
                 if self.contact_points[i].kind == "descent"), None,
            )  # fmt: skip
            if obs is not None:
                evidence.add(obs)
            answers.append((ans, obs, point if obs is not None and obs.contact else None))
            if obs is not None and obs.contact and evidence.confirmed_tip_z_m is None:
                await self._shift_test(pr, ans, request, obs, evidence, total)
            if evidence.confirmed_tip_z_m is not None:
                break
            if ans.reason not in RETRY and ans.reason is not ProbeReason.CONTACT:
                break  # no contact down to the grid's bottom, out of reach, stopped
            nxt = self._next(at_m, evidence, tried)
        best = settle(self, at_m, evidence, answers)
        for key in TOTALS:
            setattr(best, key, getattr(total, key))
        best.directions_tried = len(tried)
        best.attempts = total.attempts
        return best

    async def _shift_test(
        self,
        pr: Prober,
        first: ProbeAnswer,
        request: int | None,
        obs: Observation,
        evidence: TipEvidence,
        total: ProbeAnswer,
    ) -> None:
        """The contact ``obs`` (of the answer ``first``) checked by a descent of the same
        direction ``shift_m`` back along the stick's heading and, when that one felt nothing
        (its stick, further back, stopped above the contact at a cell it may not cross) or
        cannot be a shift (its line would be moved into its column), by one as far forward
        (:mod:`hapex.core.tip_evidence`): no turn of the tool. Its contact point is the
        terrain's when one agrees."""
        axis = np.asarray(pr.axis)
        s = shift_m(axis)
        if s is None or obs not in evidence.standing or obs.evident or first.line_m is None:
            return
        for way, at2 in zip(("back", "forward"), shift_lines(first.line_m, axis, s), strict=True):
            # Only a column whose line is the shifted point itself (near a column's edge the
            # line is moved into the column: box family seed 1's line 6 mm back was moved
            # across the heading, and its contact "agreed"): no motion for one that is not.
            cols = [
                c.column for c in descent_candidates(self.grid, at2, pr.in_reach, self.tip_radius_m)
                if is_shift(first.line_m, c.line_m, axis, s)
            ]  # fmt: skip
            if not cols:
                continue
            points0 = len(self.contact_points)
            ans = await pr.answer(at2, request, prefer=cols[0])
            add_totals(total, ans)
            shifted = ans.line_m is not None and is_shift(first.line_m, ans.line_m, axis, s)
            tip = ans.contact_tip_m if ans.reason is ProbeReason.CONTACT and shifted else None
            ok = evidence.add_shifted(obs, None if tip is None else float(tip[2]))
            total.attempts.append(
                {"direction_deg": list(direction_deg(pr.model)), "reason": ans.reason.value,
                 "lowest_m": ans.lowest_m, "cells_explored": ans.cells_explored,
                 "detail": f"shift test {1000 * s:.0f} mm {way}: {ans.detail}"
                           f" ({'agrees' if ok else 'does not agree'}"
                           f"{'' if shifted else ': its line is no shift along the heading'})",
                 "refusals": []}
            )  # fmt: skip
            if not ok:
                unconfirm(self, range(points0, len(self.contact_points)))
            if ok or (shifted and ans.reason is ProbeReason.CONTACT):
                return  # confirmed, or a contact that disagrees: the side's, likely

    def _next(
        self, at_m: tuple[float, float], evidence: TipEvidence, tried: set[int]
    ) -> Choice | None:
        """The next direction to try: with a contact waiting for confirmation, of the untried
        ones that get lower than it with what is known, the cheapest that could confirm it
        (:func:`hapex.core.tip_evidence.independent`), else the cheapest that could refute it
        (a tip that passes lower at the point shows it was the side's, and a third heading
        agreeing confirms), level ones last (a level stick near the robot could not leave the
        grid to turn the tool again: box family seed 7); else the one that gets deepest
        (:meth:`_deeper`)."""
        if not evidence.seen:
            # No direction got onto the line yet: any that gets anywhere (the benchmark world's
            # request under the overhang is answered at the fourth).
            return self._deeper(at_m, math.inf, tried)
        low = min(o.tip_z_m for o in evidence.seen)
        cand = evidence.candidate
        if cand is None:
            return self._deeper(at_m, low, tried)
        best: tuple[tuple[bool, bool, float], Choice] | None = None
        for c in self.choices(at_m):
            pr = self.probers[c.direction]
            if c.direction in tried:
                continue
            z = reachable_depth_m(c.descent, pr.sweeps, self.map, pr.in_reach)
            if z < low - 0.002:
                key = (
                    not evidence.confirms(np.asarray(pr.axis), c.descent.line_m),
                    pr.axis[2] > -0.05,
                    self._cost(c.direction, c.descent),
                )
                if best is None or key < best[0]:
                    best = (key, c)
        return best[1] if best else None
