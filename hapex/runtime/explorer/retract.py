"""Backing out: the arm retraces the line it just travelled."""

from __future__ import annotations

from collections.abc import Awaitable, Callable

import numpy as np

from hapex.core.control import StopReason
from hapex.core.grid import Index
from hapex.core.stick_force import push_base
from hapex.runtime.explorer.bookkeeping import ExplorerCore
from hapex.runtime.explorer.near_space import near_space
from hapex.runtime.explorer.status import ExploreAborted
from hapex.runtime.motion import MoveKind, MoveOutcome, move_joints

# How far on a retract goes, past where the move started, when the stick still presses there
# (see RetractMixin._back_off): a third of the stick's radius a step, to 1 cm.
BACK_OFF_STEPS_M = (0.002, 0.004, 0.007, 0.010)
# A back-off step whose way is more than this (cosine) against the force's push goes into it.
INTO_PUSH_COS = 0.2


#: A retract goes back through the contact's point first when the tip rests farther than this
#: off the straight line from that point to where the move started.
VIA_OFF_LINE_M = 0.001


def _off_line_m(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance of ``p`` from the line through ``a`` and ``b`` (from ``a`` when they meet)."""
    u = b - a
    n = float(np.linalg.norm(u))
    if n < 1e-9:
        return float(np.linalg.norm(p - a))
    u = u / n
    d = p - a
    return float(np.linalg.norm(d - (d @ u) * u))


class RetractMixin(ExplorerCore):
    async def _line(
        self, target_m: np.ndarray, speed: float, kind: MoveKind, open_cells=frozenset(), **kw
    ) -> MoveOutcome:  # type: ignore[no-untyped-def]
        """Every one-line move; a transit that ends on a stick contact is handled as a touch
        (recorded, its cell corrected, backed out: :mod:`hapex.runtime.transit_touch`). A
        transit slows where its stick passes near cells not known free
        (:mod:`hapex.runtime.explorer.near_space`), and so does a probe before its stick
        enters the target cell: the launch cell's far half (its centre to the target's face)
        was never swept, and a sliver of the target's or a neighbour's obstacle may be there."""
        if kind in (MoveKind.TRANSIT, MoveKind.PROBE) and "near" not in kw:
            kw["near"] = near_space(self)
        # Where the arm was before the move: the joint path back to it is one way out when
        # the retract along the line is refused (hapex.runtime.retract_again).
        self._line_q0: np.ndarray | None = self.rig.executor.measured_q()
        out = await super()._line(target_m, speed, kind, open_cells, **kw)
        # The last line move that moved (a millimetre or more; start, where it came to rest):
        # the way back off a force found at rest (ease_off).
        if float(np.linalg.norm(np.asarray(out.end_m) - np.asarray(out.start_m))) >= 0.001:
            self._last_moved = (np.asarray(out.start_m, float), np.asarray(out.end_m, float))
        if kind is MoveKind.TRANSIT and out.contact is not None:
            from hapex.runtime.transit_touch import on_transit_touch

            await on_transit_touch(self, out)
        return out

    async def _joint_move(self, q_to: np.ndarray) -> MoveOutcome:
        """Every joint move of the explorer's (checked the whole way by its caller, and one
        step ahead while it runs); one that ends on a stick contact is handled as a touch
        (recorded, placed where one cell alone can hold it, backed out to where it started:
        :mod:`hapex.runtime.joint_touch`)."""
        q0 = self.rig.executor.measured_q()
        self._line_q0 = None  # the last move is no line: no line's start to go back to
        out = await move_joints(self.rig.executor, q_to)
        if out.contact is not None:
            from hapex.runtime.joint_touch import on_joint_touch

            await on_joint_touch(self, out, q0)
        return out

    async def _joint_back(self, out: MoveOutcome, q_start: np.ndarray) -> None:
        """After a joint move of a turn stopped part-way (not on a contact: that one is backed
        out by :mod:`hapex.runtime.joint_touch`): back through the poses of the path it came
        by to ``q_start``, where it began. A stop when that does not get back, as a line
        retract's."""
        from hapex.runtime.joint_touch import back_along_path

        await back_along_path(self, out, q_start, "joint move back after a stop")

    async def _retract(
        self,
        to_m: np.ndarray,
        leaving: frozenset[Index] = frozenset(),
        via_m: np.ndarray | None = None,
    ) -> None:
        """Back along the line just travelled to where the move started; the stick may still
        be in the cells it is ``leaving``. ``via_m``: first back to this point of the way it
        came (where the contact was detected), when the stop left the tip off that way (a
        hard touch at transit speed pushes the stick aside by millimetres: straight to the
        start from there drags it across what it met). A line back refused on the way tries
        the other safe ways out before the run stops (:mod:`hapex.runtime.retract_again`)."""
        # (here: the module imports the explorer's near_space, whose package imports this one)
        from hapex.runtime.retract_again import refused_on_the_way, retract_again

        self._reset_latch()
        self.status.phase = "retract"
        if via_m is not None:
            here = self.rig.executor.tip_m()
            via = np.asarray(via_m, dtype=float)
            off_m = _off_line_m(here, via, np.asarray(to_m, dtype=float))
            opened = leaving | self._stick_cells_now()
            if off_m > VIA_OFF_LINE_M and self._precheck(via, opened).ok:
                self.result.refusals.append(
                    f"retract via the contact's point: the stop left the tip {1000 * off_m:.1f} mm"
                    " off the way back"
                )
                first = await self.rig.executor.move_line(
                    via, self.retract_speed_mps, MoveKind.RETRACT, opened, near=near_space(self)
                )
                if refused_on_the_way(self, first):
                    first = await retract_again(self, first, via, opened)
                self._backed(first, "retract")
                self._reset_latch()
        out = await self.rig.executor.move_line(
            to_m,
            self.retract_speed_mps,
            MoveKind.RETRACT,
            leaving | self._stick_cells_now(),
            near=near_space(self),
        )
        if refused_on_the_way(self, out):
            out = await retract_again(self, out, to_m, leaving)
        self._backed(out, "retract")
        if (
            self.rig.monitor.over_threshold
            and not await self._back_off(out, leaving)
            and not await self._ease_sideways(leaving)
        ):
            raise ExploreAborted(StopReason.CONTACT, "force still above threshold after retract")

    def _backed(self, out: MoveOutcome, what: str) -> None:
        """After a move backing out (``what`` it was): the latest contact's peak is complete;
        a stop when it did not get back (the run cannot go on from there)."""
        self._refresh_contact_peak()
        self._check_abort(out)
        if not out.reached:
            ev = self.rig.latch.event
            raise ExploreAborted(
                ev.reason if ev else StopReason.TRACKING_ERROR,
                f"{what} did not get back: {ev.detail if ev else ''}",
            )

    async def _back_off(self, out: MoveOutcome, leaving: frozenset[Index]) -> bool:
        """Still pressed after backing out to where the move started: the stick rests there
        against something (a sliver of a box in a cell held free, tangent to the stick at the
        cell's centre: box family seed 2, a probe that met it 0.3 mm into its move, the run
        stopped). On along the retract's own line (:meth:`_ease_along`)."""
        return await self._ease_along(
            np.asarray(out.target_m, float) - np.asarray(out.start_m, float), leaving
        )

    async def ease_off(self) -> bool:
        """A force over the thresholds with the arm at rest before a move moved: the stick
        came to rest pressed against something its last move met (the same sliver, a transit
        from that cell: the run stopped "force while stationary"). Back the way the last line
        move that moved came (:meth:`_ease_along`); False if it did not end here."""
        last = getattr(self, "_last_moved", None)
        if last is None:
            return False
        start, end = last
        if float(np.linalg.norm(self.rig.executor.tip_m() - end)) > 0.002:
            return False
        leaving = self._stick_cells_now()
        return await self._ease_along(start - end, leaving) or await self._ease_sideways(leaving)

    async def _ease_sideways(self, leaving: frozenset[Index]) -> bool:
        """Still pressed after backing along the line: the stick lies against something along
        its side (it grazed an edge while moving parallel to it, so the way back keeps it on
        the edge: a wall's top corner in a cell held free, an explore that stopped), or the way
        back pointed into what it rests on. On the way the force pushes the stick
        (:func:`hapex.core.stick_force.push_base`: across it for a side push, up off a box top
        the tip rests on), the same steps as :meth:`_ease_along`, each checked; False if that
        does not free it."""
        ex = self.rig.executor
        R = ex.model.fk_sensor(ex.measured_q())[:3, :3]
        u = push_base(R, self.rig.monitor.last_force_n)
        if u is None:
            return False
        return await self._ease_along(u, leaving, "eased sideways")

    async def ease_off_rest(
        self, residual_n: np.ndarray, explained: Callable[[], Awaitable[bool]]
    ) -> bool:
        """A re-tare found the stick touching something at rest under the thresholds (a graze
        of under a millimetre reads under 2 N: a probe held a cell free with the stick resting
        on a sliver of a wall a millimetre inside it, and the re-tare before the next probe
        stopped the run, "is the stick touching something?"). On the way the unexplained
        reading ``residual_n`` (sensor frame) pushes the stick, the steps of
        :meth:`_ease_along`, each checked, until ``explained()`` (the reading at rest is what
        the stick's weight explains); False if that does not come."""
        ex = self.rig.executor
        u = push_base(ex.model.fk_sensor(ex.measured_q())[:3, :3], residual_n)
        if u is None:
            return False
        return await self._step_off(
            u, self._stick_cells_now(), explained, "eased {mm} mm off a light touch found at rest"
        )

    async def _ease_along(
        self, u: np.ndarray, leaving: frozenset[Index], how: str = "backed off"
    ) -> bool:
        """From where the tip rests, on along ``u`` (:meth:`_step_off`) until the force is
        under the thresholds; False if it is not (the run stops then, as before)."""
        n = float(np.linalg.norm(u))
        if n < 1e-4:
            return False
        u = u / n
        ex = self.rig.executor
        push = push_base(ex.model.fk_sensor(ex.measured_q())[:3, :3], self.rig.monitor.last_force_n)
        if push is not None and float(u @ push) < -INTO_PUSH_COS:
            # The way points into what the stick presses on (a retract line that slopes down
            # onto a box top it grazed: its steps pressed the tip in, 9 N, and the run stopped
            # on the retract's force limit): not that way.
            return False

        async def freed() -> bool:
            return not self.rig.monitor.over_threshold

        return await self._step_off(
            u, leaving, freed, f"{how} {{mm}} mm: the stick pressed at rest"
        )

    async def _step_off(
        self,
        u: np.ndarray,
        leaving: frozenset[Index],
        done: Callable[[], Awaitable[bool]],
        say: str,
    ) -> bool:
        """From where the tip rests, on along the unit ``u``, ``BACK_OFF_STEPS_M`` at most, each
        step checked as every move is, until ``done()``; False if that does not come. ``say``
        (its ``{mm}`` the distance) goes in the refusals when it does."""
        here = self.rig.executor.tip_m()
        for d_m in BACK_OFF_STEPS_M:
            p = here + d_m * u
            if not self._precheck(p, leaving).ok:
                return False
            self._reset_latch()
            self.status.phase = "back off"
            more = await self.rig.executor.move_line(
                p, self.retract_speed_mps, MoveKind.RETRACT, leaving | self._stick_cells_now()
            )
            self._check_abort(more)
            if not more.reached:
                return False
            if await done():
                self.result.refusals.append(say.format(mm=f"{1000 * d_m:.0f}"))
                self._reset_latch()
                return True
        return False
