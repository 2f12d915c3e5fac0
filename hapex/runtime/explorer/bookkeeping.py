"""The explorer's state and bookkeeping: the map and scene, the latch, contacts, deferrals, and
the one-line moves every concern builds on."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from hapex.core.approach import LineCheck, check_line, planned_start
from hapex.core.grid import CellState, GridSpec, Index
from hapex.core.map import ContactCandidates, ExplorationMap, MapChange, Reason
from hapex.core.planners.base import Planner
from hapex.core.probe_options import DirectionTable, ProbeRule, tool_rule
from hapex.core.reach import ReachMap
from hapex.runtime.contact_figures import (
    ContactFigures,
    outside_target,
    touch_columns,
    touched_point,
)
from hapex.runtime.explorer.status import (
    RECOVERABLE,
    ExploreAborted,
    ExploreResult,
    ExplorerStatus,
    Observer,
)
from hapex.runtime.motion import MoveKind, MoveOutcome
from hapex.runtime.rig import Rig


class ExplorerCore:
    def __init__(
        self,
        rig: Rig,
        grid: GridSpec,
        planner: Planner,
        reach: ReachMap,
        cells: ExplorationMap | None = None,
        journal: Callable[[MapChange], None] | None = None,
        observer: Observer | None = None,
        blend: bool = True,
        final: bool = True,
        reachable_later: frozenset[Index] = frozenset(),
    ) -> None:
        """``final``: this run's end is the end (not-reached cells get their final state).
        With ``final=False`` (a first pass before one at another tool orientation), cells left
        unknown stay unknown, and cells in ``reachable_later`` are not called out of reach."""
        self.rig = rig
        self.grid = grid
        self.final = final
        self.reachable_later = reachable_later
        self.enter_mid_face = False
        # The candidate directions a turn of the tool may pass through (set by the direction
        # groups, hapex.runtime.passes): where the one joint move onto this direction's pose
        # is refused at every entry, the turn goes through another direction's pose at the
        # same point.
        self.turn_via: tuple[DirectionTable, ...] = ()
        self.turn_via_now = False  # only once no entry has a direct turn (EntryMixin._enter)
        # The thesis's probe rule (lateral >= 40 deg off the stick, axial along it), from the
        # profile's [tool], in every explorer; None (set explicitly) makes any probe.
        self.probe_rule: ProbeRule | None = tool_rule(
            rig.profile.tool, rig.profile.grid.above_known_free
        )
        self.planner = planner
        self.reach = reach
        self.map = cells or ExplorationMap(grid)
        self.journal = journal
        self.observer = observer
        self.blend = blend
        self.status = ExplorerStatus(grid, self.map)
        self.result = ExploreResult(self.map)
        m = rig.profile.motion
        self.probe_speed_mps = m.probe_speed_mps
        self.transit_speed_mps = m.transit_speed_mps
        self.retract_speed_mps = m.transit_speed_mps
        # Cells whose approach was refused, with the reason and the map change count then: a
        # cell is retried once the map has learned something since it was refused.
        self.deferred: dict[Index, tuple[str, int]] = {}
        self.current: Index | None = None
        self.in_reach = frozenset(i for i in grid.indices() if reach.is_in_reach(i))
        self._change_count = 0
        self._t0_s = rig.clock.now_s()
        # Latch events already looked at (see _check_stop_requests).
        self._latch_seen = len(rig.latch.history)
        # Tip positions of the stick touches during transits (hapex.runtime.transit_touch).
        self.transit_touches: list[tuple[float, ...]] = []
        # Transit segments (corner, next corner) refused before the arm moved on them, with
        # the map change count then (TransitMixin.transit_refused_again).
        self.refused_segments: dict[tuple[Index, Index], int] = {}

    # -- map and scene ---------------------------------------------------------------------
    def classify(self, index: Index, state: CellState, reason: Reason | None = None) -> None:
        change = self.map.classify(index, state, reason)
        if change is None:
            return
        self._change_count += 1
        if state is CellState.FREE and self.rig.scene is not None:
            self.rig.scene.set_free(index)
        if self.journal is not None:
            self.journal(change)
        self._notify(f"{index} {state.value}" + (f" ({reason.value})" if reason else ""))
        if state is CellState.FREE and self.map.candidates():
            self.place_candidates()

    def place_candidates(self) -> None:
        """Each contact candidate set whose cells are all free but one: that one is occupied
        (:mod:`hapex.core.probe_through`), journaled and said."""
        while True:
            placed = self.map.placed_candidates()
            if not placed:
                return
            c, cell = placed[0]
            others = ", ".join(str(i) for i in sorted(c.cells - {cell}))
            self.result.candidates_placed_later += 1
            self.classify(cell, CellState.OCCUPIED)
            self._notify(
                f"contact of the through probe of {c.target} placed in {cell}: "
                f"its other candidates ({others}) are free"
            )

    def add_candidates(self, c: ContactCandidates) -> None:
        """Keep a contact's candidate set with the map (journaled: a resumed run has it)."""
        change = self.map.add_candidates(c)
        if change is not None and self.journal is not None:
            self.journal(change)
        self.place_candidates()

    def _notify(self, event: str = "") -> None:
        st = self.status
        st.current = self.current
        st.sim_time_s = self.rig.clock.now_s() - self._t0_s
        st.force_n = self.rig.monitor.last_force_n
        st.contacts = self.result.contacts
        if event:
            st.last_event = event
        if self.observer is not None:
            self.observer(st)

    def center(self, index: Index) -> np.ndarray:
        return np.asarray(self.grid.center_m(index), dtype=float)

    def front_point(self, index: Index) -> np.ndarray:
        """The point in front of a nearest-layer cell, outside the grid (known free)."""
        return self.center(index) - np.array([self.grid.cell_size_m, 0.0, 0.0])

    def available(self) -> frozenset[Index]:
        return self.in_reach - frozenset(self.deferred)

    def _apply_resumed_scene(self) -> None:
        if self.rig.scene is not None:
            self.rig.scene.sync_free(self.map.cells(CellState.FREE))

    # -- deferral -------------------------------------------------------------------------
    def _defer(self, target: Index, why: str) -> None:
        self.deferred[target] = (why, self._change_count)
        self.result.refusals.append(f"{target}: {why}")
        self._notify(f"{target} deferred: {why}")

    def _retry_stale(self) -> bool:
        """Forget the deferrals the map has learned something since; True if there were any."""
        stale = [c for c, (_w, n) in self.deferred.items() if n < self._change_count]
        if not stale:
            return False
        self.result.deferred_retries += 1
        for c in stale:
            del self.deferred[c]
        return True

    # -- the latch --------------------------------------------------------------------------
    def _check_abort(self, outcome: MoveOutcome | None = None) -> None:
        ev = self.rig.latch.event
        if ev is not None and ev.reason not in RECOVERABLE:
            raise ExploreAborted(ev.reason, ev.detail)
        self._check_stop_requests()

    def _check_stop_requests(self) -> None:
        """Abort for any stop that is not part of exploring (operator, emergency, faults)
        tripped since the latch was last cleared, even one that arrived while a contact held
        the latch (the latch keeps its first event) or between two moves."""
        history = self.rig.latch.history
        for ev in history[self._latch_seen :]:
            if ev.reason not in RECOVERABLE:
                raise ExploreAborted(ev.reason, ev.detail)

    def _reset_latch(self) -> None:
        """Clear a contact, predicted collision or singularity stop before the next move."""
        self._check_stop_requests()
        self.rig.latch.reset()
        self._latch_seen = len(self.rig.latch.history)

    def _record_contact(self, outcome: MoveOutcome, target: Index | None) -> None:
        self.result.contacts += 1
        self.result.max_overtravel_m = max(self.result.max_overtravel_m, outcome.overtravel_m)
        if outcome.contact is not None:
            self.result.contact_records.append(self._figures(outcome, target))
        if target is not None and outside_target(
            self.grid.cell_bounds_m(target),
            outcome.contact,
            outcome.contact_tip_m,
            self.rig.sim,
            self.rig.profile.tool.stick_radius_m,
        ):
            self.result.contacts_outside_target += 1

    def _figures(self, outcome: MoveOutcome, target: Index | None) -> ContactFigures:
        ev = outcome.contact
        assert ev is not None
        mon = self.rig.monitor
        k = mon.events.index(ev) if ev in mon.events else len(mon.events) - 1
        lat_pk, ax_pk = mon.peaks_n[k] if 0 <= k < len(mon.peaks_n) else (ev.lateral_n, ev.axial_n)
        touch = None
        if self.rig.sim is not None:
            starts = [t for t, _d in self.rig.sim.contact_log if t <= ev.t_s]
            touch = starts[-1] if starts else None
        return ContactFigures(
            cell=target,
            detect_s=ev.t_s,
            zero_sent_s=ev.t_s + ev.reaction_wall_s,
            stopped_s=outcome.stopped_s,
            touch_s=touch,
            first_lateral_n=ev.lateral_n,
            first_axial_n=ev.axial_n,
            peak_lateral_n=lat_pk,
            peak_axial_n=ax_pk,
            overtravel_m=outcome.overtravel_m,
            boundary_cap_mps=outcome.boundary_caps_mps[-1] if outcome.boundary_caps_mps else None,
            boundary_speed_mps=(
                outcome.boundary_speeds_mps[-1] if outcome.boundary_speeds_mps else None
            ),
            contact_speed_mps=outcome.contact_speed_mps,
            **touch_columns(touched_point(self.rig.sim, ev)),
        )

    def _refresh_contact_peak(self) -> None:
        """After the retract: the latest contact's peak force is complete now."""
        recs = self.result.contact_records
        if not recs:
            return
        mon = self.rig.monitor
        if mon.peaks_n:
            lat_pk, ax_pk = mon.peaks_n[-1]
            recs[-1] = replace(recs[-1], peak_lateral_n=lat_pk, peak_axial_n=ax_pk)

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

    # -- lines ------------------------------------------------------------------------------
    async def _line(
        self, target_m: np.ndarray, speed: float, kind: MoveKind, open_cells=frozenset(), **kw
    ) -> MoveOutcome:  # type: ignore[no-untyped-def]
        self._reset_latch()
        return await self.rig.executor.move_line(target_m, speed, kind, open_cells, **kw)

    def _rule_refusal(self, target: Index, launch_m: np.ndarray) -> str | None:
        """Why the probe rule refuses probing ``target`` from ``launch_m`` at the current
        stick direction, or None."""
        if self.probe_rule is None:
            return None
        axis = self.rig.model.exploring_rotation()[:, 2]
        return self.probe_rule.refusal(axis, self.center(target) - launch_m)

    def _precheck(self, p_to: np.ndarray, open_cells: frozenset[Index]) -> LineCheck:
        """The line from where the arm rests to ``p_to``: refused if refused as planned, else
        the answer along the path the arm will take (:meth:`_precheck_both`)."""
        planned, real = self._precheck_both(p_to, open_cells)
        return real if planned.ok and real is not None else planned

    def _precheck_both(
        self, p_to: np.ndarray, open_cells: frozenset[Index]
    ) -> tuple[LineCheck, LineCheck | None]:
        """The line to ``p_to`` checked twice. As planned: from the grid point the last move
        was sent to (:func:`hapex.core.approach.planned_start`), every part but the stick
        keeping the planning clearance, so the answer does not depend on where within its end
        tolerance (1 mm) that move ended. Then, if that passes and the arm rests off the
        point, from the measured joints with no clearance: the path the arm will take, as the
        control loop's own check will see it (joint limits and jumps, and the stick, which
        keeps no clearance, passing a cell not known free by less than the end deviation)."""
        model, scene = self.rig.model, self.rig.scene
        q = self.rig.executor.measured_q()
        q_plan = planned_start(model, self.grid, q)
        planned = check_line(model, scene, q_plan, p_to, open_cells)
        if not planned.ok or np.array_equal(q_plan, q):
            return planned, None
        return planned, check_line(model, scene, q, p_to, open_cells, clearance_m=0.0)

    async def _settled_precheck(self, p_to: np.ndarray, open_cells: frozenset[Index]) -> LineCheck:
        """:meth:`_precheck`, with one more try when the line passes as planned but not from
        where the arm rests, a part (the stick) meeting a cell by less than the end
        deviation: the arm settles finely on the grid point it was sent to (a jog of at most
        a millimetre or two, its stopping point checked) and the line is checked again from
        there. So a probe's answer is the planned line's but where the stick's margin is
        below the fine settle's tolerance (0.5 mm)."""
        planned, real = self._precheck_both(p_to, open_cells)
        if not planned.ok or real is None or real.ok or not real.blocking:
            return real if planned.ok and real is not None else planned
        model = self.rig.model
        point = np.asarray(
            model.fk_tip(planned_start(model, self.grid, self.rig.executor.measured_q()))[:3, 3]
        )
        self.status.phase = "settle"
        # The stick may already reach into a cell not known free where the arm rests (a
        # probe that ended within its tolerance of a point whose stick margin is below it:
        # overhang seed 3, the stick 0.6 mm into the box's cell behind the top-row cell it
        # was probed into from above); the settle, a millimetre or two towards the point
        # where it is clear as planned, leaves those cells as a retract does, else its first
        # step was refused and every line from there with it (the tip could not leave).
        out = await self._line(point, self.probe_speed_mps, MoveKind.JOG, self._stick_cells_now())
        self._check_abort(out)
        self.result.settles += 1
        if not out.reached:
            return replace(real, detail=f"{real.detail} (settle on the planned start stopped)")
        return self._precheck(p_to, open_cells)
