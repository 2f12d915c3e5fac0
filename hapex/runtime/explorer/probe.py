"""Probes: one straight Jacobian move at probe speed from a free cell into a neighbouring
unknown cell, the target open to the stick only, extended without stopping while the planner
would go straight on; on contact the cell is occupied and the arm retraces its line."""

from __future__ import annotations

import copy

import numpy as np

from hapex.core.approach import check_line
from hapex.core.boundary import Boundary
from hapex.core.grid import CellState, Index
from hapex.core.map import ContactCandidates
from hapex.core.planners.base import Planner
from hapex.core.probe_through import AMBIGUOUS, contact_candidates
from hapex.runtime.explorer.retract import RetractMixin
from hapex.runtime.motion import Extension, MoveKind, MoveOutcome
from hapex.runtime.offload import off_loop
from hapex.runtime.retare import retare_if_turned


class ProbeMixin(RetractMixin):
    def _chain_ahead(self, first: Index, before: Index) -> list[tuple[Index, Index, Planner]]:
        """The straight run of cells a probe into ``first`` (from ``before``) would blend on
        to if every cell proves free: ``(cell, next cell, planner copy that chose it)`` for
        each link, in order. Each link is exactly the question the running move would ask on
        reaching the cell (the map and the scene with every earlier cell of the run free, the
        planner copy of the link before), so the answers and the decisions are the same; they
        are only asked before the arm moves instead of inside the control loop."""
        links: list[tuple[Index, Index, Planner]] = []
        hyp_map = self.map.copy()
        planner = self.planner
        scene = self.rig.scene
        freed: list[Index] = []  # cells freed in the scene for the hypothesis, restored after
        available = self.available()
        cur, prev = first, before
        try:
            while True:
                hyp_map.classify(cur, CellState.FREE)
                hyp_planner = copy.deepcopy(planner)
                nxt = hyp_planner.next_step(hyp_map, cur, available)
                if nxt is None or nxt.is_transit:
                    break
                direction = tuple(c - p for c, p in zip(cur, prev, strict=True))
                if tuple(n - c for n, c in zip(nxt.target, cur, strict=True)) != direction:
                    break
                q_cur = self.reach.q_of(cur)
                if q_cur is None:
                    break
                chk = check_line(
                    self.rig.model,
                    scene,
                    q_cur,
                    self.center(nxt.target),
                    frozenset({cur, nxt.target}),
                )
                if not chk.ok:
                    break
                links.append((cur, nxt.target, hyp_planner))
                # The next question is asked once this cell has been passed: free by then.
                if scene is not None and cur in scene.obstacle_cells:
                    scene.set_free(cur)
                    freed.append(cur)
                planner, prev, cur = hyp_planner, cur, nxt.target
        finally:
            if scene is not None:
                for cell in freed:
                    scene.set_obstacle(cell)
        return links

    def _boundary(self, cell: Index) -> Boundary:
        """The unknown cell a probe heads into, entered at probe speed."""
        lo, hi = self.grid.cell_bounds_m(cell)
        return Boundary(lo, hi, self.probe_speed_mps)

    async def _retare(self, target: Index, opened: frozenset[Index]) -> bool:
        """Tare again if the tool turned (at rest, the stick in known-free space), easing it off
        a light touch first if it rests on one (:func:`hapex.runtime.retare.retare_if_turned`);
        True when it was eased and the line to the target from where it now rests is refused."""
        record = await retare_if_turned(self.rig, self.ease_off_rest)
        if record is None or not record.eased:
            return False
        return not self._precheck(self.center(target), opened).ok

    async def _probe(self, target: Index, launch_m: np.ndarray, launch: Index | None) -> None:
        """Probe ``target`` from the free point ``launch_m`` (cell ``launch``, or outside)."""
        self.status.phase = "probe"
        self.status.target = target
        refused = self._rule_refusal(target, launch_m)
        if refused is not None:
            self._defer(target, refused)
            return
        chk = await self._settled_precheck(self.center(target), frozenset({target}))
        if not chk.ok:
            self._defer(target, chk.detail)
            return
        if await self._retare(target, frozenset({target})):
            self._defer(target, "eased off a light touch at rest: the line from there is refused")
            return
        chain: list[Index] = [target]
        passed: list[Index] = []
        decided: dict[Index, Planner] = {}
        # Every extension this probe could blend into, worked out now with the arm at rest
        # (planner queries and line checks take 10-70 ms, more than a control period).
        ahead = self._chain_ahead(target, launch) if self.blend and launch is not None else []

        def extend(_cur_m: np.ndarray) -> Extension | None:
            if not ahead:
                return None
            cur, nxt, hyp_planner = ahead.pop(0)
            assert cur == chain[-1]
            chain.append(nxt)
            decided[cur] = hyp_planner
            self.status.target = nxt
            return Extension(self.center(nxt), frozenset({cur, nxt}), boundary=self._boundary(nxt))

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

        # Transit speed while the stick is in known-free space, probe speed from just before
        # it enters the target cell (the boundary).
        out = await self._line(
            self.center(target),
            max(self.transit_speed_mps, self.probe_speed_mps),
            MoveKind.PROBE,
            frozenset({target}),
            extend=extend,
            on_passed=on_passed,
            boundary=self._boundary(target),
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
        # Stopped before the centre of the first cell still ahead (an extension may already
        # have opened the next): the tip is in that cell, the stick maybe in the next ones.
        here, leaving = chain[0], frozenset(chain)
        if out.contact is not None:
            self._record_contact(out, here)
            self.classify(here, CellState.OCCUPIED)
            self.result.bumps += 1
            self._notify(f"contact in {here}: {ev.detail if ev else ''}")
            await self._retract(last_launch, leaving)
            return
        self._check_abort(out)
        # Refused on the way (predicted collision, singularity): back out, try again later.
        self._defer(
            here, f"probe stopped: {ev.reason.value if ev else '?'} {ev.detail if ev else ''}"
        )
        await self._retract(last_launch, leaving)

    async def _probe_through(
        self, target: Index, launch_m: np.ndarray, through: frozenset[Index]
    ) -> bool:
        """Probe ``target`` from the free point ``launch_m`` with the stick (only) let through
        the unknown cells ``through`` (:mod:`hapex.core.probe_through`): all of the move at
        probe speed (the stick may meet something from its first millimetre), no blending,
        the target free when the tip reaches its centre; a contact placed in the one opened
        cell the stick at rest overlaps, else kept as a candidate set with the map (or, with
        none, placed nowhere); either way the tip ends back at the launch. False when the probe
        ended on a contact."""
        self.status.phase = "probe"
        self.status.target = target
        refused = self._rule_refusal(target, launch_m)
        if refused is not None:
            self._defer(target, refused)
            return True
        opened = frozenset({target}) | through
        chk = await self._settled_precheck(self.center(target), opened)
        if not chk.ok:
            self._defer(target, chk.detail)
            return True
        if await self._retare(target, opened):
            self._defer(target, "eased off a light touch at rest: the line from there is refused")
            return True
        # The stick may meet something in any opened cell: it enters their bounding box no
        # faster than the speed whose stop fits the overtravel budget, as a probe enters its
        # target.
        boxes = np.array([self.grid.cell_bounds_m(c) for c in opened], dtype=float)
        lo, hi = boxes[:, 0].min(axis=0), boxes[:, 1].max(axis=0)
        out = await self._line(
            self.center(target),
            self.probe_speed_mps,
            MoveKind.PROBE,
            opened,
            boundary=Boundary((lo[0], lo[1], lo[2]), (hi[0], hi[1], hi[2]), self.probe_speed_mps),
        )
        self.status.probes += 1
        self.result.through_probes += 1
        if out.reached:
            self.classify(target, CellState.FREE)
            self.result.moves += 1
            self._notify(f"through probe of {target} (across {sorted(through)}): free")
            # Back to the launch at once: the stick still lies across cells not known free,
            # which no other move may start in.
            await self._retract(launch_m, opened)
            return True
        ev = out.stop
        if out.contact is not None:
            self.result.through_contacts += 1
            await self._place_through_contact(out, target, through, opened)
            await self._retract(launch_m, opened)
            return False
        self._check_abort(out)
        self._defer(
            target, f"probe stopped: {ev.reason.value if ev else '?'} {ev.detail if ev else ''}"
        )
        await self._retract(launch_m, opened)
        return True

    async def _place_through_contact(
        self, out: MoveOutcome, target: Index, through: frozenset[Index], opened: frozenset[Index]
    ) -> None:
        """Where a through probe's contact is (:func:`hapex.core.probe_through.contact_candidates`,
        the stick where the arm rests after the stop): in its one candidate (occupied), in one
        of several (a set kept with the map), or nowhere known."""
        q = self.rig.executor.measured_q()
        stick = [
            (np.asarray(c.a_m), np.asarray(c.b_m), float(c.radius_m))
            for c in self.rig.model.collision_capsules(q)
            if getattr(c.part, "value", "") == "stick"
        ]
        not_free = [c for c in self.grid.indices() if not self.map.is_free(c)]
        cands = await off_loop(self.rig.clock, contact_candidates, self.grid, stick, not_free)
        crossed = ", ".join(str(c) for c in sorted(through))
        explained = any(self.map.state(c) is CellState.OCCUPIED for c in cands)
        if len(cands) == 1 and all(self.map.is_unknown(c) for c in cands):
            (cell,) = cands
            self._record_contact(out, cell)
            self.result.through_placed += 1
            self.classify(cell, CellState.OCCUPIED)
            self._notify(
                f"contact on the through probe of {target} (across {crossed}): in {cell}, the "
                "one opened cell the stick overlaps"
            )
            if cell != target:
                self._defer(target, "its through probe met something in a crossed cell")
            return
        self._record_contact(out, None)
        if len(cands) > 1 and not explained:
            self.result.through_candidate_sets += 1
            self._defer(target, "contact on its through probe: in one of several cells")
            self._notify(
                f"contact on the through probe of {target} (across {crossed}): in one of "
                f"{', '.join(str(c) for c in sorted(cands))}"
            )
            self.add_candidates(ContactCandidates(cands, target))
            return
        self.result.through_unplaced += 1
        self._defer(target, AMBIGUOUS)
        why = f"a known obstacle among {sorted(cands)}" if explained else "no cell to place it in"
        self._notify(
            f"contact on the through probe of {target} (across {crossed}): not placed ({why})"
        )
