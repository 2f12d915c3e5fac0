"""Entering and leaving the grid: the tip goes to the known-free point in front of a
nearest-layer cell, probes or enters it, and leaves through known-free cells to the near face."""

from __future__ import annotations

import numpy as np

from hapex.core.approach import check_joint_path, planned_capsules
from hapex.core.directions import angle_deg
from hapex.core.grid import Index
from hapex.core.planners.base import Step, free_bfs, path_to
from hapex.core.probe_options import outside_configuration
from hapex.runtime.explorer.probe import ProbeMixin
from hapex.runtime.explorer.transit import TransitMixin
from hapex.runtime.launch_check import launch_refusal
from hapex.runtime.motion import MoveKind


class EntryMixin(ProbeMixin, TransitMixin):
    async def _travel_and_probe(self, step: Step) -> None:
        """The planner's step: refused before travelling when the probe cannot be made from
        its launch cell (:func:`hapex.runtime.launch_check.launch_refusal`), else the transit
        there through known-free cells and the probe; every refusal defers the target."""
        refused = launch_refusal(self, step)
        if refused is not None:
            self._defer(step.target, refused)
            return
        if not await self._transit_to(step):
            return
        await self._probe(step.target, self.center(step.launch), step.launch)

    def front_configuration(self, cell: Index) -> np.ndarray | None:
        """An arm configuration with the tip in front of ``cell`` that collides with nothing."""
        q_seed = self.reach.q_of(cell)
        if q_seed is None:
            return None
        ik = self.rig.model.ik_tip(self.front_point(cell), q_seed)
        if not ik.converged:
            return None
        scene = self.rig.scene
        if scene is not None and scene.check_open(planned_capsules(self.rig.model, ik.q)).collides:
            return None
        return ik.q

    def _from_center(self, index: Index) -> float:
        w_n, h_n, _ = self.grid.shape
        return abs(index[0] - (w_n - 1) / 2) + abs(index[1] - (h_n - 1) / 2)

    def entry_cells(self) -> list[Index]:
        """Nearest-layer cells that can be probed from outside the grid: bottom row first, or,
        for a pass that starts with the tool turned (``enter_mid_face``), the middle first."""
        cells = [i for i in self.grid.indices() if i[2] == 0 and i in self.in_reach]
        if self.enter_mid_face:
            return sorted(cells, key=lambda i: (self._from_center(i), i[1], i[0]))
        return sorted(cells, key=lambda i: (i[1], i[0]))

    async def _go_to_front(self, cell: Index) -> bool:
        """Bring the tip to the free point in front of ``cell``; False if it has none."""
        q_front = self.front_configuration(cell)
        if q_front is None:
            return False
        front = self.front_point(cell)
        ex = self.rig.executor
        q_now = ex.measured_q()
        R_now, R_ref = self.rig.model.fk_tip(q_now)[:3, :3], self.rig.model.exploring_rotation()
        # There already with the stick at this direction (its roll is free): the tip alone
        # there, the stick still at the last direction's, is not (its entry line jumped 39
        # deg at the first step: wall-gap family seed 9).
        if (
            float(np.linalg.norm(ex.tip_m(q_now) - front)) < 0.002
            and float(np.linalg.norm(R_now[:, 2] - R_ref[:, 2])) < 0.035
        ):
            return True
        R_err = R_now - R_ref
        chk = self._precheck(front, frozenset()) if float(np.linalg.norm(R_err)) < 0.05 else None
        self._reset_latch()
        if chk is not None and chk.ok:
            self.status.phase = "to the front of the grid"
            out = await self._line(front, self.transit_speed_mps, MoveKind.TRANSIT)
        else:
            # Reorienting: the whole joint path is checked against everything not known free
            # before the arm moves (and again one step ahead while it moves).
            path = check_joint_path(self.rig.model, self.rig.scene, q_now, q_front)
            legs = [q_front] if path.ok else self._turn_via(q_now, q_front)
            if not legs:
                self.result.refusals.append(f"reorientation to the front of {cell}: {path.detail}")
                return False
            self.status.phase = "to ready pose"
            for q in legs:
                q_start = self.rig.executor.measured_q()
                self._reset_latch()
                out = await self._joint_move(q)
                if not out.reached:
                    break
            self._check_abort(out)
            if not out.reached and out.contact is None:
                # Stopped part-way (a step ahead would have met a cell not known free: the
                # arm's path is not the straight joint path checked before it moved): back the
                # way it came to where this move began (every leg begins with the tip at the
                # same point in front of the grid), so the tip is not left inside the grid
                # with the run taking it for out in front (pillars seed 1: every later turn
                # then began there and was refused).
                await self._joint_back(out, q_start)
        self._check_abort(out)
        if not out.reached:
            ev = out.stop
            self.result.refusals.append(
                f"front of {cell} not reached: {ev.reason.value + ' ' + ev.detail if ev else ''}"
            )
            return False
        return True

    def _turn_via(self, q_now: np.ndarray, q_front: np.ndarray) -> list[np.ndarray]:
        """Where the one joint move from ``q_now`` (the tip in front of the near face) to
        ``q_front`` is refused (it swings the stick into the grid: a turn between wrist
        branches), two: to another candidate direction's pose with the tip where it is, then
        on to ``q_front``, both joint paths checked against everything not known free. The
        directions nearest to the two ends' axes first; empty when none passes."""
        if not self.turn_via_now:
            return []
        model, scene, s = self.rig.model, self.rig.scene, self.grid.cell_size_m
        tip = np.asarray(model.fk_tip(q_now)[:3, 3], dtype=float)
        near = self.grid.index_of((float(tip[0]) + s, float(tip[1]), float(tip[2])))
        if near is None or near[2] != 0:
            return []
        a0 = model.fk_tip(q_now)[:3, 2]
        a1 = model.fk_tip(q_front)[:3, 2]
        for t in sorted(self.turn_via, key=lambda t: angle_deg(t.axis, a0) + angle_deg(t.axis, a1)):
            q_mid = outside_configuration(t.model, scene, t.reach, near, tip)
            if q_mid is None:
                continue
            if (
                check_joint_path(model, scene, q_now, q_mid).ok
                and check_joint_path(model, scene, q_mid, q_front).ok
            ):
                return [q_mid, q_front]
        return []

    async def _enter(self) -> bool:
        """Get the tip into a free cell of the grid; False when no entry cell is left. Every
        entry cell with a direct turn first; only where none has one, turns through another
        direction's pose (:meth:`_turn_via`, two joint moves instead of one)."""
        unenterable: list[Index] = []
        if await self._enter_cells(unenterable):
            return True
        if self.turn_via:
            self.turn_via_now = True
            try:
                if await self._enter_cells(unenterable):
                    return True
            finally:
                self.turn_via_now = False
        # The arm cannot get into the grid: say why for the cells it could not enter.
        for cell in dict.fromkeys(unenterable):
            self._defer(cell, "not enterable from the front")
        return False

    async def _enter_cells(self, unenterable: list[Index]) -> bool:
        for cell in self.entry_cells():
            if self.map.is_free(cell):
                if await self.enter_free(cell):
                    return True
                continue
            if not self.map.is_unknown(cell) or cell in self.deferred:
                continue
            refused = self._rule_refusal(cell, self.front_point(cell))
            if refused is not None:
                self._defer(cell, refused)
                continue
            if not await self._go_to_front(cell):
                unenterable.append(cell)  # probed from inside later, once the arm is in
                continue
            await self._probe(cell, self.front_point(cell), None)
            if self.map.is_free(cell):
                return True
        return False

    async def enter_free(self, cell: Index) -> bool:
        """From outside the grid, into the known-free nearest-layer ``cell`` through the point
        in front of it; False (with the reason among the refusals) if that fails."""
        if not await self._go_to_front(cell):
            return False
        chk = self._precheck(self.center(cell), frozenset())
        if not chk.ok:
            self.result.refusals.append(f"entry into free {cell}: {chk.detail}")
            return False
        out = await self._line(self.center(cell), self.transit_speed_mps, MoveKind.TRANSIT)
        self._check_abort(out)
        if out.reached:
            self.current = cell
            return True
        why = f"{out.stop.reason.value} {out.stop.detail}" if out.stop else ""
        self.result.refusals.append(f"entry into {cell} stopped: {why}")
        await self._retract(self.front_point(cell))
        return False

    async def _probe_from_front(self) -> bool:
        """Probe the next nearest-layer cell not approachable from inside from the front;
        False when none is left."""
        rest = [c for c in self.entry_cells() if self.map.is_unknown(c) and c not in self.deferred]
        if not rest:
            return False
        refused = self._rule_refusal(rest[0], self.front_point(rest[0]))
        if refused is not None:
            self._defer(rest[0], refused)
            return True
        if await self._go_to_front(rest[0]):
            await self._probe(rest[0], self.front_point(rest[0]), None)
            if self.map.is_free(rest[0]):
                self.current = rest[0]
        if self.map.is_unknown(rest[0]):
            self._defer(rest[0], "not enterable from the front")
        return True

    async def leave_grid(self, towards: Index | None = None) -> bool:
        """Take the tip out of the grid: through known-free cells to a free cell of the
        nearest layer, then out to the free point in front of it. False if there is none.
        Through the one nearest the middle of the near face, or (``towards``) the one with the
        shortest way to ``towards`` (the free path and on along the face)."""
        if self.current is None:
            return True
        dist, parent = free_bfs(self.map, self.current)
        # Leave in the middle of the near face: the tool turns there for the next pass, as far
        # from the robot body below as the grid allows.
        if towards is None:
            exits = sorted((self._from_center(i), d, i) for i, d in dist.items() if i[2] == 0)
        else:
            exits = sorted(
                (d + sum(abs(a - b) for a, b in zip(i, towards, strict=True)), 0, i)
                for i, d in dist.items()
                if i[2] == 0
            )
        start = self.current
        for _c, _d, cell in exits:
            if self.current != start:
                # A refused exit left the tip part-way (a transit stops at the corner before a
                # refused segment): the next exit's path starts where the tip is, not where the
                # search began (a line from there was checked; the retract of a stopped
                # segment goes back to the segment's first corner).
                start = self.current
                assert start is not None
                _dist, parent = free_bfs(self.map, start)
            path = path_to(parent, cell)
            if len(path) > 1:
                step = Step(target=cell, path=path)
                refused = self.transit_refused_again(step)
                if refused is not None:
                    self._defer(cell, refused)
                    continue
                if not await self._transit_to(step):
                    continue
            self.current = cell
            front = self.front_point(cell)
            chk = self._precheck(front, frozenset())
            if not chk.ok:
                continue
            out = await self._line(front, self.transit_speed_mps, MoveKind.TRANSIT)
            self._check_abort(out)
            if out.reached:
                self.current = None
                return True
        return False
