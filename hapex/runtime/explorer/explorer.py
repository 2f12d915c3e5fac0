"""The run: step the coverage planner, refuse before travelling, and give every cell not
reached its final state with its reason."""

from __future__ import annotations

import time

from hapex.core.grid import CellState, Index
from hapex.core.map import Reason
from hapex.core.passable import passable_cells, passable_path
from hapex.core.planners.base import Step, free_bfs, path_to
from hapex.runtime.explorer.above import AboveMixin
from hapex.runtime.explorer.status import REACH_TO_REASON, ExploreResult


class Explorer(AboveMixin):
    # A run that is not the last announces "pass done" at its end, unless its caller does it
    # once the caller's own probes at that direction are made too.
    announce_pass_done = True

    def classify_unreachable(self) -> None:
        for idx in self.grid.indices():
            if idx in self.in_reach or not self.map.is_unknown(idx):
                continue
            if idx in self.reachable_later:
                continue
            cell = self.reach.cells[idx]
            self.classify(
                idx, CellState.OUT_OF_REACH, REACH_TO_REASON.get(cell.reason, Reason.NO_IK)
            )

    async def run(self) -> ExploreResult:
        w0 = time.perf_counter()
        t0 = self._t0_s = self.rig.clock.now_s()
        self.classify_unreachable()
        self._apply_resumed_scene()
        try:
            needs_entry = self.current is None or not self.map.is_free(self.current)
            if needs_entry and not await self._enter():
                return self._finish(w0, t0)
            assert self.current is not None
            while True:
                self._check_stop_requests()
                step = self.planner.next_step(self.map, self.current, self.available())
                if step is None:
                    if self._retry_stale():
                        continue
                    # Nearest-layer cells not approachable from inside: enter from the front.
                    if await self._probe_from_front():
                        continue
                    break
                refused = self._rule_refusal(step.target, self.center(step.launch))
                if refused is not None:
                    self._defer(step.target, refused)
                    continue
                await self._travel_and_probe(step)
        finally:
            self.rig.pacer.zero(self.rig.clock.now_s())
        return self._finish(w0, t0)

    def finalize_unreached(self, entry: list[Index] | None = None) -> None:
        """Give every cell still unknown its final state and reason."""
        for idx in list(self.deferred):
            if self.map.is_unknown(idx):
                self.classify(idx, CellState.BLOCKED, Reason.NO_SAFE_APPROACH)
        for change in self.map.mark_enclosed(self.entry_cells() if entry is None else entry):
            if self.journal is not None:
                self.journal(change)

    def _finish(self, w0: float, t0: float) -> ExploreResult:
        if self.final:
            self.finalize_unreached()
        self.result.sim_time_s = self.rig.clock.now_s() - t0
        self.result.wall_time_s = time.perf_counter() - w0
        self.result.tool_path_m = self.rig.executor.tool_path_m
        self.result.line_path_m = self.rig.executor.line_path_m
        self.status.phase = "done"
        if self.final or self.announce_pass_done:
            self._notify("done" if self.final else "pass done")
        return self.result

    def passable(self) -> frozenset[Index]:
        """The known-free cells the tip can pass through at this direction
        (:func:`hapex.core.passable.passable_cells`; computed once per map change)."""
        key = self._change_count
        cached = getattr(self, "_passable_cache", None)
        if cached is not None and cached[0] == key:
            return cached[1]  # type: ignore[no-any-return]
        result = passable_cells(
            self.map.cells(CellState.FREE), self.reach, self.rig.model, self.rig.scene
        )
        self._passable_cache = (key, result)
        return result

    def passable_path(self, start: Index, goal: Index) -> tuple[Index, ...] | None:
        """The shortest path of face neighbours from ``start`` to ``goal`` through
        :meth:`passable` cells (``start`` itself may be any free cell); None if there is none."""
        return passable_path(self.grid, self.passable(), start, goal)

    async def probe_planned(
        self, target: Index, launch: Index, through: frozenset[Index] = frozenset()
    ) -> bool:
        """Probe ``target`` from the free cell ``launch`` (a probe found possible at this
        direction, e.g. by :func:`hapex.core.probe_options.probeable_cells`), travelling there
        through known-free cells first. False when the tip is outside the grid or has no free
        path to ``launch``; refusals on the way defer the target as any probe's do.
        ``through``: the unknown cells the stick may cross (a through probe,
        :meth:`_probe_through`; False also when it ended on a contact)."""
        if self.current is None or not self.map.is_unknown(target):
            return False
        path = self.passable_path(self.current, launch)
        if path is None:
            _dist, parent = free_bfs(self.map, self.current)
            if launch not in parent:
                return False
            path = path_to(parent, launch)
        step = Step(target=target, path=path)
        refused = self._rule_refusal(target, self.center(launch))
        if refused is not None:
            self._defer(target, refused)
            return False
        try:
            if not await self._transit_to(step):
                return False
            if through:
                return await self._probe_through(target, self.center(launch), through)
            await self._probe(target, self.center(launch), launch)
        finally:
            self.rig.pacer.zero(self.rig.clock.now_s())
        return True
