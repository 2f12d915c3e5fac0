"""The descent across a cell a box fills only in part (issue 15, the partial-cell class): free
space known finer than cells (:mod:`hapex.core.free_sweeps`) recorded from the prober's own
contactless moves, and a fan of stick sweeps that fills what a blocked leg needs.

**Recording.** Every probe or transit line move of the prober adds the stick's poses at its
control steps (the measured joints, through the stick's forward kinematics) to the run's
:class:`~hapex.core.free_sweeps.FreeSweeps` (one per map: every direction's prober shares it)
when no contact and no stop came over the move; a move that ended on a contact or a stop adds
its poses up to ``LAG_S`` before that (the force is read late by the DAQ's low-pass and
latency and the monitor's stop delay: about 15 ms in ``sim``; 50 ms taken). Retracts and
jogs add nothing (a retract starts pressed).

**The fan.** A leg that only part of can be made because the stick alone would cross cells
the map does not know free (a box filling part of a cell beside the column, touched, so
occupied; or cells no probe could reach) is swept first: with the tip at the leg's top, the
stick (at the descent's direction) is moved across its own plane of motion to each of a few
offsets (:func:`~hapex.core.free_sweeps.fan_offsets_m`, sideways, 1.7 mm apart), down the
leg there, back up, and at last back onto the line. Each move is a probe's: checked before it
starts (only the stick may enter those cells and the leg's open cell; the arm's other parts
keep to known-free cells), at probe speed lowered to the stop budget, contact armed; a touch
stops it and is kept as a contact point (kind ``fan``: the box's side or top, finer than a
cell; it classifies no cell), and the stick backs out the way it came. Then the leg goes as far
down as its stick, grown by what it may stray from its plan (``DESCENT_MARGIN_M``) and half
the test's step, is covered where it crosses those cells (:func:`~hapex.core.free_sweeps.
covered_leg`); the executor lets the stick alone into them on that move (every other part,
and the stick in every other cell, as before). The stick is the sensor: a touch there stops it
as a probe's does; what the coverage adds is that the descent crosses only space the sweeps
proved free, so a contact on it is the terrain on the line, not what the fan found beside it.
"""

from __future__ import annotations

from typing import Any
from weakref import WeakKeyDictionary

import numpy as np

from hapex.core.boundary import speed_within_stop_m
from hapex.core.descent import Descent
from hapex.core.free_sweeps import (
    DESCENT_MARGIN_M,
    CoveredLeg,
    FreeMargins,
    FreeSweeps,
    covered_leg,
    fan_offsets_m,
)
from hapex.core.grid import Index
from hapex.core.map import ExplorationMap
from hapex.runtime.motion import MoveKind, MoveOutcome
from hapex.runtime.prober_base import ProberBase

LAG_S = 0.05
STICK = "tool_stick"

_FREE: WeakKeyDictionary[ExplorationMap, FreeSweeps] = WeakKeyDictionary()


def free_sweeps_of(cells: ExplorationMap, margins: FreeMargins) -> FreeSweeps:
    """The run's free sweeps (one per map)."""
    fs = _FREE.get(cells)
    if fs is None:
        fs = _FREE[cells] = FreeSweeps(margins)
    return fs


class FanMixin(ProberBase):
    # Off by default (BENCHMARKS.md 6b, eleventh session: on box seeds 20 and 3, a lone
    # request each, it gained no answer and cost 7 to 13 min of computation per request; see
    # hapex.core.free_sweeps, "Where it stops"); ``record_free`` records the contactless moves
    # without the fan.
    fan_enabled = False
    record_free = False

    @property
    def free(self) -> FreeSweeps:
        prof = self.rig.profile
        return free_sweeps_of(
            self.map,
            FreeMargins.from_thresholds(
                prof.tool.stick_radius_m,
                prof.contact.lateral_threshold_n,
                prof.contact.axial_threshold_n,
                prof.sensor.contact_stiffness_n_per_m,
            ),
        )

    # -- recording -----------------------------------------------------------------------------
    async def _line(  # type: ignore[no-untyped-def]
        self, target_m: np.ndarray, speed: float, kind: MoveKind, open_cells=frozenset(), **kw
    ) -> MoveOutcome:
        ex = self.rig.executor
        i0 = len(ex.trajectory)
        out = await super()._line(target_m, speed, kind, open_cells, **kw)
        if (self.fan_enabled or self.record_free) and kind in (MoveKind.PROBE, MoveKind.TRANSIT):
            self._record_free(ex.trajectory[i0:], out)
        return out

    def _record_free(self, points: list[Any], out: MoveOutcome) -> int:
        """The move's stick poses into the free sweeps (see the module doc)."""
        ends = [ev.t_s for ev in (out.contact, out.stop) if ev is not None]
        if ends:
            t_end = min(ends) - LAG_S
            points = [p for p in points if p.t_s <= t_end]
        if len(points) < 2:
            return 0
        model = self.rig.model
        roots, tips = [], []
        for p in points:
            cap = next(c for c in model.collision_capsules(np.asarray(p.q_rad)) if c.name == STICK)
            roots.append(np.asarray(cap.a_m, float))
            tips.append(np.asarray(cap.b_m, float))
        return self.free.add_move(np.array(roots), np.array(tips))

    # -- the covered leg -------------------------------------------------------------------------
    def _covered(self, plan: Descent, h: int, may: Any) -> CoveredLeg | None:
        """Leg ``h`` as far as the map and the sweeps allow it (from the tip where it rests,
        on the line at level ``h``)."""
        q = self.rig.executor.measured_q()
        if float(np.linalg.norm(self.rig.executor.tip_m(q) - np.asarray(plan.point(h)))) > 0.003:
            return None
        return covered_leg(
            self.model, self.sweeps.scene, self.grid, q, np.asarray(plan.point(h - 1)), may,
            self.free,
        )  # fmt: skip

    async def fan_prefix(
        self, plan: Descent, h: int, may: Any, part: tuple[float, float, float] | None
    ) -> tuple[np.ndarray, frozenset[Index]] | None:
        """Where leg ``h`` may go down to with the sweeps (after a fan where its stick alone
        wants cells not covered) and the cells its stick crosses there by their coverage; None
        when that is no deeper than ``part`` (the map's own prefix)."""
        if not self.fan_enabled or h >= plan.above_h:
            return None
        cov = self._covered(plan, h, may)
        if cov is None:
            return None
        if cov.wanted and cov.bottom_m is not None:
            await self._fan(plan, h, cov.wanted, np.asarray(cov.bottom_m))
            cov = self._covered(plan, h, may)
        if cov is None or cov.point_m is None:
            return None
        if part is not None and cov.point_m[2] > part[2] - 0.002:
            return None
        if cov.point_m[2] > plan.point(h)[2] - 0.002:
            return None
        return np.asarray(cov.point_m), cov.crossed

    async def _fan(
        self, plan: Descent, h: int, cells: frozenset[Index], bottom_m: np.ndarray
    ) -> None:
        """The fan of sweeps beside leg ``h`` (see the module doc), down to ``bottom_m``."""
        axis = np.asarray(self.axis, float)
        n = np.cross(axis, np.array([0.0, 0.0, 1.0]))
        if float(np.linalg.norm(n)) < 0.1:
            return  # a stick near vertical: its plane of motion is not defined
        n /= float(np.linalg.norm(n))
        top = np.asarray(plan.point(h), float)
        need = self.tip_radius_m + DESCENT_MARGIN_M + 0.002
        # The band across the plane where the cells lie (their boxes projected on n).
        s = self.grid.cell_size_m
        lo, hi = need, -need
        for c in cells:
            base = np.asarray(self.grid.center_m(c)) - s / 2 - top
            proj = [float(n @ (base + s * np.array([i & 1, i >> 1 & 1, i >> 2 & 1])))
                    for i in range(8)]  # fmt: skip
            lo, hi = min(lo, min(proj)), max(hi, max(proj))
        offsets = fan_offsets_m(max(lo, -need), min(hi, need), self.free.margins.free_radius_m)
        opened = cells | plan.leg_open(h)
        self.status.phase = "fan"
        bottom = np.asarray(bottom_m, float)
        for a in offsets:
            t, b = top + a * n, bottom + a * n
            if not await self._fan_move(t, opened):
                continue
            if await self._fan_move(b, opened):
                await self._fan_move(t, opened)
        await self._fan_move(top, opened)
        self.status.phase = "descent"

    async def _fan_move(self, p: np.ndarray, opened: frozenset[Index]) -> bool:
        """One move of the fan (see the module doc); False when it did not get there."""
        ex = self.rig.executor
        if float(np.linalg.norm(ex.tip_m() - p)) < 0.0005:
            return True
        here = opened | self._stick_cells_now()
        chk = self._precheck(p, here)
        if not chk.ok:
            self.result.refusals.append(f"fan move to {np.round(p, 4).tolist()}: {chk.detail}")
            return False
        start = ex.tip_m()
        self._contact_kind = "fan"
        try:
            out = await self._line(p, self._descent_speed_mps(p), MoveKind.PROBE, here)
        finally:
            self._contact_kind = "probe"
        if out.contact is not None:
            self._contact_kind = "fan"
            self._record_contact(out, None)
            self._contact_kind = "probe"
        self._check_abort(out)
        if out.reached:
            return True
        await self._retract(start, here)
        return False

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
