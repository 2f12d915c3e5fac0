"""The prober's state and its moves between descents: the probe rule at its stick direction,
the contacts it keeps, back to a cell's centre and onto the reach table's branch before every
transit and probe, exploring the cells a move needs (:class:`~hapex.core.need_planner.
NeedPlanner`), and entering the grid through known-free cells (see :mod:`hapex.runtime.prober`).
"""

from __future__ import annotations

import numpy as np

from hapex.core.grid import CellState, Index
from hapex.core.kinematics import ArmModel
from hapex.core.need_planner import NeedPlanner
from hapex.core.planners.base import Step, free_bfs, straightest_path
from hapex.core.sweep import SweepCache
from hapex.core.tip_evidence import descent_pitch_refusal, tip_evident
from hapex.runtime.explorer import Explorer
from hapex.runtime.motion import MoveKind, MoveOutcome
from hapex.runtime.probe_answer import ContactPoint


class ProberBase(Explorer):
    """The explorer's moves, driven by the needs of one descent after another."""

    def __init__(  # type: ignore[no-untyped-def]
        self, *args, lookahead_levels: int = 2, model: ArmModel | None = None, **kwargs
    ) -> None:
        """``model``: the arm model of this prober's stick direction (its reach table is the
        ``reach`` argument); the rig's model by default."""
        super().__init__(*args, **kwargs)
        # The probe rule (the profile's, as every explorer's) applies to the prober's probes
        # (the need planner makes only the steps it allows) and to its descents (a vertical
        # probe: refused at a direction whose stick is too near vertical and not along it).
        self.model = model or self.rig.model
        self.lookahead_levels = max(1, lookahead_levels)
        # Cells an attempt to start the descent at one level may classify before the next
        # level up is tried.
        self.start_budget = 3 * (self.grid.shape[0] + self.grid.shape[2])
        self.reseat_rad = 0.035  # 2 degrees
        self.sweeps = SweepCache(self.model, self.grid, self.reach.q_of, self._q_front)
        self.planner = self.needs = NeedPlanner(
            self.grid, self.sweeps, near=self._near, allows=self.rule_allows
        )
        self.contact_points: list[ContactPoint] = []
        self._request: int | None = None
        self.lowest_m = float("inf")  # the lowest tip of the current descent without contact
        self._contact_kind = "probe"
        self.tip_radius_m = self.rig.profile.tool.stick_radius_m

    # -- the probe rule ----------------------------------------------------------------------
    def rule_allows(self, launch: Index | None, target: Index) -> bool:
        """Whether the probe rule allows probing ``target`` from ``launch`` (None: from the
        point in front of the grid) at this prober's stick direction."""
        if self.probe_rule is None:
            return True
        start = self.front_point(target) if launch is None else self.center(launch)
        axis = self.model.exploring_rotation()[:, 2]
        return self.probe_rule.allows(axis, self.center(target) - np.asarray(start))

    def descent_refusal(self) -> str | None:
        """Why this stick direction may not descend, or None: it points less far down than
        ``[tool] descent_min_pitch_deg`` (up: its root lower than its tip,
        :mod:`hapex.core.tip_evidence`), or the probe rule refuses a probe straight down at
        it."""
        axis = self.model.exploring_rotation()[:, 2]
        low = descent_pitch_refusal(axis, self.rig.profile.tool.descent_min_pitch_deg)
        if low is not None or self.probe_rule is None:
            return low
        return self.probe_rule.refusal(axis, np.array([0.0, 0.0, -1.0]))

    def tip_evident(self, lateral_n: float, axial_n: float) -> bool:
        """A descent contact that is the tip's by itself (the stick straight down, the axial
        force the larger: :func:`hapex.core.tip_evidence.tip_evident`)."""
        axis = self.model.exploring_rotation()[:, 2]
        return tip_evident(axis, lateral_n, axial_n, self.rig.profile.tool.probe_axial_max_deg)

    @property
    def axis(self) -> tuple[float, float, float]:
        """The stick's direction (root to tip, base frame) at this prober's direction."""
        a = self.model.exploring_rotation()[:, 2]
        return (float(a[0]), float(a[1]), float(a[2]))

    # -- geometry helpers --------------------------------------------------------------------
    def _q_front(self, cell: Index) -> np.ndarray | None:
        q_seed = self.reach.q_of(cell)
        if q_seed is None:
            return None
        ik = self.model.ik_tip(self.front_point(cell), q_seed)
        return ik.q if ik.converged else None

    def _near(self) -> Index | None:
        """The grid cell nearest the tip (the tip may be outside the grid)."""
        tip = self.rig.executor.tip_m()
        g = self.grid
        s = g.cell_size_m
        idx = [int((tip[k] - g.origin_m[k]) // s) for k in (1, 2, 0)]
        return tuple(min(max(v, 0), n - 1) for v, n in zip(idx, g.shape, strict=True))  # type: ignore[return-value]

    def _record_contact(self, outcome: MoveOutcome, target: Index | None) -> None:
        super()._record_contact(outcome, target)
        c = outcome.contact
        tip = outcome.contact_tip_m
        if c is None or tip is None:
            return
        self.contact_points.append(
            ContactPoint(
                c.t_s,
                (float(tip[0]), float(tip[1]), float(tip[2])),
                self._contact_kind,
                target,
                self._request,
                c.lateral_n,
                c.axial_n,
            )
        )

    # -- the arm on the table's branch ---------------------------------------------------------
    async def _reseat(self) -> None:
        """With the tip resting at the centre of a free cell, bring the joints back onto the
        reach table's solution of that cell when they have drifted from it (long descents and
        blends near the wrist's singular region do): line checks start from the measured
        joints, and a drifted wrist makes them refuse lines the table's pose makes easily.
        A joint move, collision-checked every step."""
        cell = self.current
        if cell is None or not self.map.is_free(cell):
            return
        q_table = self.reach.q_of(cell)
        if q_table is None:
            return
        ex = self.rig.executor
        q = ex.measured_q()
        if float(np.linalg.norm(ex.tip_m(q) - self.center(cell))) > 0.003:
            return
        if float(np.max(np.abs(self.rig.model.joint_delta(q, q_table)))) < self.reseat_rad:
            return
        self._reset_latch()
        self.status.phase = "re-seat"
        out = await self._joint_move(q_table)
        self._check_abort(out)
        self._reset_latch()

    async def _to_centre(self) -> None:
        """Back from the descent's line to the centre of the free cell the tip is in (the
        way it came: within that cell), where every transit and probe starts."""
        cell = self.current
        if cell is None or not self.map.is_free(cell):
            return
        ex = self.rig.executor
        c = self.center(cell)
        if float(np.linalg.norm(ex.tip_m() - c)) < 0.002:
            return
        if not self._precheck(c, frozenset()).ok:
            return
        out = await self._line(c, self.transit_speed_mps, MoveKind.TRANSIT)
        self._check_abort(out)

    async def _transit_to(self, step: Step) -> bool:
        await self._to_centre()
        await self._reseat()
        return await super()._transit_to(step)

    async def _probe(self, target: Index, launch_m: np.ndarray, launch: Index | None) -> None:
        if launch is not None:
            await self._to_centre()
            await self._reseat()
        await super()._probe(target, launch_m, launch)

    # -- exploring what is needed ----------------------------------------------------------
    async def explore_needs(
        self,
        cells: frozenset[Index],
        extra: frozenset[Index] = frozenset(),
        budget: int | None = None,
    ) -> set[Index]:
        """Make ``cells`` (and what their probes need) known free, and ``extra`` known if it
        can be; return the ``cells`` not known free. Stops when one of ``cells`` proves
        occupied, or (``budget``) after classifying that many cells."""
        # Only these cells and what their probes need: needs left over from an earlier call
        # (another start level, another request) are not explored on the way.
        self.needs.needs = set(cells) | set(extra)
        self.status.phase = "exploring what the descent needs"
        unknown0 = self.map.unknown_count

        def missing() -> set[Index]:
            return {c for c in cells if not self.map.is_free(c)}

        entered = False
        while True:
            self._check_stop_requests()
            if not missing() and not any(self.map.is_unknown(c) for c in extra):
                return set()
            if budget is not None and unknown0 - self.map.unknown_count >= budget:
                return missing()
            if any(self.map.state(c) is CellState.OCCUPIED for c in cells):
                return missing()
            inside = self.current is not None and self.map.is_free(self.current)
            nxt = self.needs.next(self.map, self.current if inside else None, self.available())
            if nxt is None:
                # From outside the grid the planner sees only probes from the front: after a
                # turn of the tool the space explored at the other direction is entered
                # through known-free cells first, and the probes are planned from there (box
                # family seed 1 at 35 down, 60 right: the cell beside the column, needed by the
                # descent's first leg, was left unexplored).
                if not inside and not entered:
                    entered = True
                    if await self._enter_near(cells | extra):
                        continue
                if self._retry_stale():
                    continue
                return missing()
            if nxt.from_front:
                if inside and not await self.leave_grid(towards=nxt.target):
                    self._defer(nxt.target, "could not leave the grid to enter it from the front")
                    continue
                self.current = None
                if not await self._go_to_front(nxt.target):
                    self._defer(nxt.target, "not enterable from the front")
                    continue
                await self._probe(nxt.target, self.front_point(nxt.target), None)
                continue
            await self._travel_and_probe(nxt.step)

    async def _enter_near(self, cells: frozenset[Index]) -> bool:
        """From outside the grid into the known-free space nearest ``cells`` (through
        known-free cells); False when there is none to enter."""
        if self.current is not None or not cells:
            return False
        free = [c for c in self.map.cells(CellState.FREE) if c in self.in_reach]
        if not free:
            return False

        def dist(c: Index) -> int:
            return min(sum(abs(a - b) for a, b in zip(c, t, strict=True)) for t in cells)

        return await self._enter_towards(min(free, key=lambda c: (dist(c), c)))

    async def _enter_towards(self, cell: Index) -> bool:
        """From outside the grid into the known-free nearest-layer cell nearest ``cell``
        through known-free cells (a retry at another direction finds the space it needs
        known already, and must come in without probing)."""
        if not self.map.is_free(cell):
            return False
        dist, _parent = free_bfs(self.map, cell)
        for _d, entry in sorted((d, c) for c, d in dist.items() if c[2] == 0):
            if entry not in self.in_reach or not await self._go_to_front(entry):
                continue
            chk = self._precheck(self.center(entry), frozenset())
            if not chk.ok:
                self.result.refusals.append(f"entry into free {entry}: {chk.detail}")
                continue
            self.status.phase = "into the grid"
            out = await self._line(self.center(entry), self.transit_speed_mps, MoveKind.TRANSIT)
            self._check_abort(out)
            if out.reached:
                self.current = entry
                return True
            await self._retract(self.front_point(entry))
        return False

    async def _go_to_cell(self, cell: Index) -> bool:
        """Transit through known-free cells to the centre of the free ``cell`` (entering the
        grid through known-free cells first when the tip is outside it)."""
        if self.current == cell:
            return True
        if self.current is None and not await self._enter_towards(cell):
            return False
        if self.current is None or not self.map.is_free(self.current):
            return False
        # A transit refused only by unknown cells (the stick of a steep or sideways direction
        # trails over cells no earlier direction needed: box family seed 1, the start cell of
        # a top behind a taller box at 35 down, 60 right) explores them and goes on.
        for _try in range(3):
            if self.current == cell:
                return True
            try:
                path = straightest_path(self.map, self.current, cell)
            except ValueError:
                return False
            if await self._transit_to(Step(target=cell, path=path)):
                return True
            if not await self._open_transit(cell):
                return False
        return self.current == cell

    async def _open_transit(self, cell: Index) -> bool:
        """After a refused transit towards ``cell``: explore the unknown cells that refused its
        next segment from where the tip is; False when something else refused it, or they
        could not all be made free."""
        if self.current is None or not self.map.is_free(self.current) or self.current == cell:
            return False
        try:
            segs = Step(target=cell, path=straightest_path(self.map, self.current, cell)).segments
        except ValueError:
            return False
        if not segs:
            return False
        await self._to_centre()
        chk = self._precheck(self.center(segs[0][1]), frozenset())
        unknown = frozenset(c for c in chk.blocking if self.map.is_unknown(c))
        if chk.ok or not chk.blocking or unknown != chk.blocking or not unknown <= self.in_reach:
            return False
        self.result.refusals.append(f"transit to {cell}: exploring {sorted(unknown)[:4]}")
        await self.explore_needs(unknown, budget=self.start_budget)
        return all(self.map.is_free(c) for c in unknown)

    async def get_ready(self) -> None:
        """From wherever the arm is (home, another orientation), a joint move to the free
        point in front of a nearest-layer cell, at this orientation: from there the tip
        reaches the front of the others by straight lines outside the grid."""
        if self.current is not None:
            return
        ex = self.rig.executor
        q_now = ex.measured_q()
        R_err = self.rig.model.fk_tip(q_now)[:3, :3] - self.rig.model.exploring_rotation()
        if float(np.linalg.norm(R_err)) < 0.05:
            return
        # The explorer's entry order (bottom row first, from the right): the poses the arm
        # reaches from home by a collision-free joint move.
        for cell in self.entry_cells():
            if await self._go_to_front(cell):
                return
