"""The main job: step the coverage planner and move the stick through the grid, cell by cell.

Motion over the grid (architecture.md):

- every cell's IK is precomputed and seeded from its neighbours (the reach table); cells with no
  solution are out of reach before the arm moves;
- a probe is one straight Jacobian move at probe speed from a free cell into a neighbouring
  unknown cell, the target cell open to the stick only; the line is checked (reach, joint
  continuity, singularity, collisions) before the arm moves, and again one control step ahead
  while it moves;
- while a probe runs, the planner is asked what it would do if the cell proves free: when the
  answer is the next cell straight on, the move is extended without stopping;
- on contact the arm stops at once, the cell is marked occupied and the arm retraces its line
  back to the cell it came from;
- a transit to a far cell follows the planner's path through known-free cells, merged into
  straight segments, at transit speed;
- a cell whose approach is refused (collision with unknown space, singularity) is deferred and
  retried when more is known; only when nothing else can be learned is it reported blocked,
  with its reason. No random sampling planner anywhere.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hapex.core.approach import LineCheck, check_line
from hapex.core.control import StopReason
from hapex.core.grid import CellState, GridSpec, Index
from hapex.core.map import Classification, ExplorationMap, Reason
from hapex.core.planners.base import Planner, Step
from hapex.core.reach import ReachMap, ReachReason
from hapex.runtime.motion import Extension, MoveKind, MoveOutcome, move_joints
from hapex.runtime.rig import Rig

Observer = Callable[["ExplorerStatus"], None]


@dataclass
class ExplorerStatus:
    """What the live view shows; updated as the run goes."""

    grid: GridSpec
    map: ExplorationMap
    current: Index | None = None
    target: Index | None = None
    phase: str = "starting"
    contacts: int = 0
    probes: int = 0
    sim_time_s: float = 0.0
    force_n: tuple[float, float, float] = (0.0, 0.0, 0.0)
    last_event: str = ""


@dataclass
class ExploreResult:
    map: ExplorationMap
    moves: int = 0  # probes that found a free cell
    bumps: int = 0  # probes that found an occupied cell
    transits: int = 0
    transit_cells: int = 0
    contacts: int = 0
    contacts_outside_target: int = 0
    max_overtravel_m: float = 0.0
    deferred_retries: int = 0
    refusals: list[str] = field(default_factory=list)
    stop: str | None = None
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    tool_path_m: float = 0.0

    @property
    def grid_path_m(self) -> float:
        s = self.map.grid.cell_size_m
        return (self.moves + self.bumps + self.transit_cells) * s


class ExploreAborted(Exception):
    """The run stopped for a reason other than the map being complete."""

    def __init__(self, reason: StopReason, detail: str) -> None:
        super().__init__(f"{reason.value}: {detail}")
        self.reason = reason
        self.detail = detail


# Stops the explorer handles itself (the move is retracted and the cell classified or deferred);
# any other stop ends the run.
_RECOVERABLE = frozenset(
    {StopReason.CONTACT, StopReason.COLLISION_PREDICTED, StopReason.SINGULARITY}
)

_REACH_TO_REASON = {
    ReachReason.BODY_COLLISION: Reason.ARM_COLLISION,
    ReachReason.SELF_COLLISION: Reason.ARM_COLLISION,
}


class Explorer:
    def __init__(
        self,
        rig: Rig,
        grid: GridSpec,
        planner: Planner,
        reach: ReachMap,
        cells: ExplorationMap | None = None,
        journal: Callable[[Classification], None] | None = None,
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

    # -- moves --------------------------------------------------------------------------------
    def _check_abort(self, outcome: MoveOutcome | None = None) -> None:
        ev = self.rig.latch.event
        if ev is not None and ev.reason not in _RECOVERABLE:
            raise ExploreAborted(ev.reason, ev.detail)
        self._check_stop_requests()

    def _check_stop_requests(self) -> None:
        """Abort for any stop that is not part of exploring (operator, emergency, faults)
        tripped since the latch was last cleared, even one that arrived while a contact held
        the latch (the latch keeps its first event) or between two moves."""
        history = self.rig.latch.history
        for ev in history[self._latch_seen :]:
            if ev.reason not in _RECOVERABLE:
                raise ExploreAborted(ev.reason, ev.detail)

    def _reset_latch(self) -> None:
        """Clear a contact, predicted collision or singularity stop before the next move."""
        self._check_stop_requests()
        self.rig.latch.reset()
        self._latch_seen = len(self.rig.latch.history)

    def _record_contact(self, outcome: MoveOutcome, target: Index | None) -> None:
        self.result.contacts += 1
        self.result.max_overtravel_m = max(self.result.max_overtravel_m, outcome.overtravel_m)
        tip = outcome.contact_tip_m
        if target is not None and tip is not None:
            lo, hi = self.grid.cell_bounds_m(target)
            slack = self.rig.profile.tool.stick_radius_m + 0.02
            inside = all(a - slack <= v <= b + slack for a, v, b in zip(lo, tip, hi, strict=True))
            if not inside:
                self.result.contacts_outside_target += 1

    async def _retract(self, to_m: np.ndarray, leaving: frozenset[Index] = frozenset()) -> None:
        """Back along the line just travelled to where the move started; the stick may still
        be in the cells it is ``leaving``."""
        self._reset_latch()
        self.status.phase = "retract"
        out = await self.rig.executor.move_line(
            to_m, self.retract_speed_mps, MoveKind.RETRACT, leaving
        )
        self._check_abort(out)
        if not out.reached:
            ev = self.rig.latch.event
            raise ExploreAborted(
                ev.reason if ev else StopReason.TRACKING_ERROR,
                f"retract did not get back: {ev.detail if ev else ''}",
            )
        if self.rig.monitor.over_threshold:
            raise ExploreAborted(StopReason.CONTACT, "force still above threshold after retract")

    async def _line(
        self, target_m: np.ndarray, speed: float, kind: MoveKind, open_cells=frozenset(), **kw
    ) -> MoveOutcome:  # type: ignore[no-untyped-def]
        self._reset_latch()
        return await self.rig.executor.move_line(target_m, speed, kind, open_cells, **kw)

    def _precheck(self, p_to: np.ndarray, open_cells: frozenset[Index]) -> LineCheck:
        q = self.rig.executor.measured_q()
        return check_line(self.rig.model, self.rig.scene, q, p_to, open_cells)

    async def _transit_to(self, step: Step) -> bool:
        """Follow the step's free path; False (and the target deferred) if a segment is refused."""
        if not step.is_transit:
            return True
        self.status.phase = "transit"
        self.result.transits += 1
        for a, b in step.segments:
            target = self.center(b)
            chk = self._precheck(target, frozenset())
            if not chk.ok:
                self._defer(step.target, f"transit {a}->{b} refused: {chk.detail}")
                return False
            out = await self._line(target, self.transit_speed_mps, MoveKind.TRANSIT)
            self.result.transit_cells += sum(abs(x - y) for x, y in zip(a, b, strict=True))
            if out.contact is not None:
                # Contact in known-free space: something moved in. Stop the run honestly.
                self._record_contact(out, None)
                raise ExploreAborted(
                    StopReason.CONTACT,
                    f"contact during transit near {b}: {out.stop.detail if out.stop else ''}",
                )
            self._check_abort(out)
            if not out.reached:
                self._defer(
                    step.target, f"transit {a}->{b} stopped: {out.stop.detail if out.stop else ''}"
                )
                await self._retract(self.center(a))
                return False
            self.current = b
        return True

    def _defer(self, target: Index, why: str) -> None:
        self.deferred[target] = (why, self._change_count)
        self.result.refusals.append(f"{target}: {why}")
        self._notify(f"{target} deferred: {why}")

    async def _probe(self, target: Index, launch_m: np.ndarray, launch: Index | None) -> None:
        """Probe ``target`` from the free point ``launch_m`` (cell ``launch``, or outside)."""
        self.status.phase = "probe"
        self.status.target = target
        chk = self._precheck(self.center(target), frozenset({target}))
        if not chk.ok:
            self._defer(target, chk.detail)
            return
        chain: list[Index] = [target]
        passed: list[Index] = []
        decided: dict[Index, Planner] = {}
        prev_cell = launch

        def extend(_cur_m: np.ndarray) -> Extension | None:
            if not self.blend or launch is None:
                return None
            cur = chain[-1]
            prev = chain[-2] if len(chain) > 1 else passed[-1] if passed else prev_cell
            hyp_map = self.map.copy()
            hyp_map.classify(cur, CellState.FREE)
            hyp_planner = copy.deepcopy(self.planner)
            nxt = hyp_planner.next_step(hyp_map, cur, self.available())
            if nxt is None or nxt.is_transit or prev is None:
                return None
            direction = tuple(c - p for c, p in zip(cur, prev, strict=True))
            if tuple(n - c for n, c in zip(nxt.target, cur, strict=True)) != direction:
                return None
            q_cur = self.reach.q_of(cur)
            if q_cur is None:
                return None
            hyp_check = check_line(
                self.rig.model,
                self.rig.scene,
                q_cur,
                self.center(nxt.target),
                frozenset({cur, nxt.target}),
            )
            if not hyp_check.ok:
                return None
            chain.append(nxt.target)
            decided[cur] = hyp_planner
            self.status.target = nxt.target
            return Extension(self.center(nxt.target), frozenset({cur, nxt.target}))

        def on_passed(_p: np.ndarray) -> None:
            cell = chain.pop(0)
            passed.append(cell)
            self.classify(cell, CellState.FREE)
            self.result.moves += 1
            self.status.probes += 1
            self.current = cell
            # The planner copy that answered "if this cell is free" made exactly the decision
            # the real planner would make now (same map, same state): it becomes the planner,
            # so the planner's state follows every decision without asking twice.
            hyp = decided.pop(cell, None)
            if hyp is not None:
                self.planner = hyp
                return
            real = self.planner.next_step(self.map, cell, self.available())
            if chain and (real is None or real.target != chain[0]):
                self.result.refusals.append(
                    f"planner changed its mind after {cell}: {real.target if real else None}"
                )

        out = await self._line(
            self.center(target),
            self.probe_speed_mps,
            MoveKind.PROBE,
            frozenset({target}),
            extend=extend,
            on_passed=on_passed,
        )
        last = chain[-1]
        last_launch = (
            self.center(self.current) if self.current is not None and out.passed_m else launch_m
        )
        self.status.probes += 1
        if out.reached:
            self.classify(last, CellState.FREE)
            self.result.moves += 1
            self.current = last
            return
        ev = out.stop
        if out.contact is not None:
            self._record_contact(out, last)
            self.classify(last, CellState.OCCUPIED)
            self.result.bumps += 1
            self._notify(f"contact in {last}: {ev.detail if ev else ''}")
            await self._retract(last_launch, frozenset({last}))
            return
        self._check_abort(out)
        # Refused on the way (predicted collision, singularity): back out, try again later.
        self._defer(
            last, f"probe stopped: {ev.reason.value if ev else '?'} {ev.detail if ev else ''}"
        )
        await self._retract(last_launch, frozenset({last}))

    # -- the run ------------------------------------------------------------------------------
    def classify_unreachable(self) -> None:
        for idx in self.grid.indices():
            if idx in self.in_reach or not self.map.is_unknown(idx):
                continue
            if idx in self.reachable_later:
                continue
            cell = self.reach.cells[idx]
            self.classify(
                idx, CellState.OUT_OF_REACH, _REACH_TO_REASON.get(cell.reason, Reason.NO_IK)
            )

    def front_configuration(self, cell: Index) -> np.ndarray | None:
        """An arm configuration with the tip in front of ``cell`` that collides with nothing."""
        q_seed = self.reach.q_of(cell)
        if q_seed is None:
            return None
        ik = self.rig.model.ik_tip(self.front_point(cell), q_seed)
        if not ik.converged:
            return None
        if self.rig.scene is not None:
            caps = self.rig.model.collision_capsules(ik.q)
            if self.rig.scene.check_open(caps, ()).collides:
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
        if float(np.linalg.norm(ex.tip_m(q_now) - front)) < 0.002:
            return True
        R_err = self.rig.model.fk_tip(q_now)[:3, :3] - self.rig.model.exploring_rotation()
        chk = self._precheck(front, frozenset()) if float(np.linalg.norm(R_err)) < 0.05 else None
        self._reset_latch()
        if chk is not None and chk.ok:
            self.status.phase = "to the front of the grid"
            out = await self._line(front, self.transit_speed_mps, MoveKind.TRANSIT)
        else:
            self.status.phase = "to ready pose"
            out = await move_joints(ex, q_front)
        self._check_abort(out)
        if not out.reached:
            ev = out.stop
            self.result.refusals.append(
                f"front of {cell} not reached: {ev.reason.value + ' ' + ev.detail if ev else ''}"
            )
            return False
        return True

    async def _enter(self) -> bool:
        """Get the tip into a free cell of the grid; False when no entry cell is left."""
        unenterable: list[Index] = []
        for cell in self.entry_cells():
            if self.map.is_free(cell):
                if await self._go_to_front(cell):
                    chk = self._precheck(self.center(cell), frozenset())
                    if not chk.ok:
                        self.result.refusals.append(f"entry into free {cell}: {chk.detail}")
                        continue
                    out = await self._line(
                        self.center(cell), self.transit_speed_mps, MoveKind.TRANSIT
                    )
                    self._check_abort(out)
                    if out.reached:
                        self.current = cell
                        return True
                    why = f"{out.stop.reason.value} {out.stop.detail}" if out.stop else ""
                    self.result.refusals.append(f"entry into {cell} stopped: {why}")
                    await self._retract(self.front_point(cell))
                continue
            if not self.map.is_unknown(cell) or cell in self.deferred:
                continue
            if not await self._go_to_front(cell):
                unenterable.append(cell)  # probed from inside later, once the arm is in
                continue
            await self._probe(cell, self.front_point(cell), None)
            if self.map.is_free(cell):
                return True
        # The arm cannot get into the grid: say why for the cells it could not enter.
        for cell in unenterable:
            self._defer(cell, "not enterable from the front")
        return False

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
                    stale = [c for c, (_w, n) in self.deferred.items() if n < self._change_count]
                    if stale:
                        self.result.deferred_retries += 1
                        for c in stale:
                            del self.deferred[c]
                        continue
                    # Nearest-layer cells not approachable from inside: enter from the front.
                    rest = [
                        c
                        for c in self.entry_cells()
                        if self.map.is_unknown(c) and c not in self.deferred
                    ]
                    if rest:
                        if await self._go_to_front(rest[0]):
                            await self._probe(rest[0], self.front_point(rest[0]), None)
                            if self.map.is_free(rest[0]):
                                self.current = rest[0]
                        if self.map.is_unknown(rest[0]):
                            self._defer(rest[0], "not enterable from the front")
                        continue
                    break
                if step.is_transit:
                    # Refuse before travelling: can the probe be made from the launch cell?
                    q_launch = self.reach.q_of(step.launch)
                    if q_launch is not None:
                        chk = check_line(
                            self.rig.model,
                            self.rig.scene,
                            q_launch,
                            self.center(step.target),
                            frozenset({step.target}),
                        )
                        if not chk.ok:
                            self._defer(step.target, chk.detail)
                            continue
                if not await self._transit_to(step):
                    continue
                await self._probe(step.target, self.center(step.launch), step.launch)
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

    async def leave_grid(self) -> bool:
        """Take the tip out of the grid: through known-free cells to the nearest free cell of
        the nearest layer, then out to the free point in front of it. False if there is none."""
        from hapex.core.planners.base import free_bfs, path_to

        if self.current is None:
            return True
        dist, parent = free_bfs(self.map, self.current)
        # Leave in the middle of the near face: the tool turns there for the next pass, as far
        # from the robot body below as the grid allows.
        exits = sorted((self._from_center(i), d, i) for i, d in dist.items() if i[2] == 0)
        for _c, _d, cell in exits:
            path = path_to(parent, cell)
            if len(path) > 1 and not await self._transit_to(Step(target=cell, path=path)):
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

    def _finish(self, w0: float, t0: float) -> ExploreResult:
        if self.final:
            self.finalize_unreached()
        self.result.sim_time_s = self.rig.clock.now_s() - t0
        self.result.wall_time_s = time.perf_counter() - w0
        self.result.tool_path_m = self.rig.executor.tool_path_m
        self.status.phase = "done"
        self._notify("done" if self.final else "pass done")
        return self.result
