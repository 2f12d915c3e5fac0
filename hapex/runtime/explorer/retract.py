"""Backing out: the arm retraces the line it just travelled."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from hapex.core.control import StopReason
from hapex.core.grid import Index
from hapex.runtime.explorer.bookkeeping import ExplorerCore
from hapex.runtime.explorer.status import ExploreAborted
from hapex.runtime.motion import MoveKind, MoveOutcome


class RetractMixin(ExplorerCore):
    async def _line(
        self, target_m: np.ndarray, speed: float, kind: MoveKind, open_cells=frozenset(), **kw
    ) -> MoveOutcome:  # type: ignore[no-untyped-def]
        """Every one-line move; a transit that ends on a stick contact is handled as a touch
        (recorded, its cell corrected, backed out: :mod:`hapex.runtime.transit_touch`)."""
        out = await super()._line(target_m, speed, kind, open_cells, **kw)
        if kind is MoveKind.TRANSIT and out.contact is not None:
            from hapex.runtime.transit_touch import on_transit_touch

            await on_transit_touch(self, out)
        return out

    async def _retract(self, to_m: np.ndarray, leaving: frozenset[Index] = frozenset()) -> None:
        """Back along the line just travelled to where the move started; the stick may still
        be in the cells it is ``leaving``."""
        self._reset_latch()
        self.status.phase = "retract"
        out = await self.rig.executor.move_line(
            to_m, self.retract_speed_mps, MoveKind.RETRACT, leaving | self._stick_cells_now()
        )
        self._refresh_contact_peak()
        self._check_abort(out)
        if not out.reached:
            ev = self.rig.latch.event
            raise ExploreAborted(
                ev.reason if ev else StopReason.TRACKING_ERROR,
                f"retract did not get back: {ev.detail if ev else ''}",
            )
        if self.rig.monitor.over_threshold:
            raise ExploreAborted(StopReason.CONTACT, "force still above threshold after retract")

    def _stick_cells_now(self, margin_m: float = 0.0) -> frozenset[Index]:
        """The cells not known free the stick overlaps (or comes within ``margin_m`` of) where
        the arm rests now: after a contact, the stop's overtravel (millimetres) may have carried
        the stick into a cell next to the one it was opened for (or its body against a
        neighbour it grazed); the retract backs it out of those too, along the line it came in
        on."""
        if self.rig.scene is None:
            return frozenset()
        caps = self.rig.model.collision_capsules(self.rig.executor.measured_q())
        stick = [
            replace(c, radius_m=c.radius_m + margin_m) if margin_m > 0.0 else c
            for c in caps
            if getattr(c.part, "value", "") == "stick"
        ]
        report = self.rig.scene.check_open(stick, ())
        return frozenset(h.obstacle for h in report.hits if not isinstance(h.obstacle, str))
