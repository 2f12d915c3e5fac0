"""One lateness rule for every kind of move: a control step that starts too late stops the arm
under control, the move is re-planned from the measured state and carries on; repeated
lateness holds the arm at rest until the loop keeps time again; only lateness that goes on
ends the run.

A step that starts more than ``watchdog_s`` after its deadline means the arm has been running
on an old command (the pacer's dead-man has already begun to brake). The loop then trips a
:attr:`~hapex.core.control.StopReason.LATE_STEP` stop, which brakes from the last point sent
with all joints in proportion (the tool stays on its path), waits for the arm to stand still,
clears that stop and plans the rest of the same move from where the arm is.

``max_stops`` late stops within ``window_s`` say the machine is not keeping time (measured on
the 2-core benchmark machine, a virtual machine: bursts of 70-100 ms stalls a few seconds apart
over some 20 s that an unrelated ``SCHED_FIFO`` 30 process saw at the same instants, with the
hypervisor's steal time rising). The arm, braked, then holds at rest with a zero command
(:mod:`hapex.runtime.motion.late_hold`) until the loop has kept time for ``quiet_s``, and the
move carries on. A hold that sees no such quiet within ``hold_timeout_s``, or the
``max_holds``-th hold within ``hold_window_s``, trips a
:attr:`~hapex.core.control.StopReason.WATCHDOG` stop instead, which only an operator clears,
with the figures in its reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum


class LateVerdict(Enum):
    BRAKE = "brake"  # brake, re-plan from the measured state, carry on
    HOLD = "hold"  # repeated: brake, hold at rest until the loop keeps time, then carry on
    ABORT = "abort"  # lateness went on after holds: the run stops (WATCHDOG)


@dataclass(frozen=True)
class LateHold:
    """A hold at rest after repeated lateness: when it began, how long it held, and the
    latest tick it saw while holding (0 when every tick was on time)."""

    t_s: float
    held_s: float
    worst_late_s: float
    quiet: bool  # it ended on ``quiet_s`` of ticks on time (False: it timed out)


@dataclass
class LateSteps:
    """The late stops of a run and the rule that turns them into a hold, or an abort."""

    watchdog_s: float
    max_stops: int = 3
    window_s: float = 60.0
    quiet_s: float = 5.0
    hold_timeout_s: float = 30.0
    max_holds: int = 3
    hold_window_s: float = 600.0
    stops: list[tuple[float, float]] = field(default_factory=list)  # (t_s, late_s)
    holds: list[LateHold] = field(default_factory=list)
    _counted_from_s: float = -math.inf  # a hold starts the count of late stops anew

    @property
    def count(self) -> int:
        return len(self.stops)

    def is_late(self, late_s: float) -> bool:
        return late_s > self.watchdog_s

    def _recent(self, t_s: float, counted_from_s: float | None = None) -> list[tuple[float, float]]:
        start = self._counted_from_s if counted_from_s is None else counted_from_s
        since = max(t_s - self.window_s, start)
        return [(t, late) for t, late in self.stops if since <= t <= t_s]

    def record(self, t_s: float, late_s: float) -> LateVerdict:
        """Count a late stop at ``t_s`` and say what follows it."""
        self.stops.append((t_s, late_s))
        if len(self._recent(t_s)) < self.max_stops:
            return LateVerdict.BRAKE
        earlier = [h for h in self.holds if h.t_s >= t_s - self.hold_window_s]
        if len(earlier) + 1 >= self.max_holds:
            return LateVerdict.ABORT
        return LateVerdict.HOLD

    def held(self, hold: LateHold) -> None:
        """A hold ended: its late stops are not counted towards the next one."""
        self.holds.append(hold)
        self._counted_from_s = hold.t_s + hold.held_s

    def abort_reason(self, t_s: float, hold: LateHold | None = None) -> str:
        """The WATCHDOG stop's reason, with the figures (after a ``hold``: the late stops that
        led to it)."""
        recent = self._recent(t_s) if hold is None else self._recent(hold.t_s, -math.inf)
        span = recent[-1][0] - recent[0][0] if recent else 0.0
        figures = ", ".join(f"{late * 1000:.0f}" for _, late in recent)
        text = (
            f"{len(recent)} control steps started late within {span:.1f} s ({figures} ms; "
            f"limit {self.watchdog_s * 1000:.0f} ms)"
        )
        if hold is not None and not hold.quiet:
            return text + (
                f", and held at rest for {hold.held_s:.1f} s the loop never kept time for "
                f"{self.quiet_s:.1f} s (latest tick {hold.worst_late_s * 1000:.0f} ms late)"
            )
        earlier = [h for h in self.holds if h.t_s >= t_s - self.hold_window_s]
        if earlier:
            text += f", after {len(earlier)} hold(s) at rest within {self.hold_window_s:.0f} s"
        return text

    def describe(self, late_s: float) -> str:
        return (
            f"control step started {late_s * 1000:.0f} ms late (limit "
            f"{self.watchdog_s * 1000:.0f} ms): braked, re-planning from the measured state"
        )
