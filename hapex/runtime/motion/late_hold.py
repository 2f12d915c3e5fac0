"""The hold at rest after repeated lateness (:mod:`hapex.runtime.motion.late`).

The arm has been braked by the late stop and stands still; the latch still holds that stop and
the pacer sends zero. The loop ticks at its control period and measures each tick's lateness
as a control step would, without commanding anything: once ``quiet_s`` of ticks have all
started within the limit, the machine keeps time again and the move may be re-planned. A hold
that sees no such quiet within ``hold_timeout_s`` ends with ``quiet`` False (the caller stops
the run); any other stop tripped meanwhile (operator, sensor, fault) ends it at once.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from hapex.core.control import StopReason
from hapex.runtime.motion.late import LateHold

if TYPE_CHECKING:
    from hapex.runtime.motion.executor import MotionExecutor


async def hold_until_on_time(ex: MotionExecutor) -> LateHold | None:
    """Hold the braked arm at rest until the loop keeps time (see the module); None when
    another stop tripped meanwhile. The hold is recorded in ``ex.late`` when it ends."""
    late = ex.late
    clock = ex.clock
    history_before = len(ex.latch.history)
    t_start = clock.now_s()
    ex.pacer.zero(t_start)
    quiet_from = t_start
    worst_s = 0.0
    t_k = t_start
    while True:
        t_k += ex.period_s
        await clock.sleep_until(t_k)
        now = clock.now_s()
        if len(ex.latch.history) > history_before:
            return None
        tick_late_s = max(0.0, now - t_k)
        if late.is_late(tick_late_s):
            worst_s = max(worst_s, tick_late_s)
            quiet_from = now
            t_k = now  # tick on from here, as a re-planned move's steps would
        quiet = now - quiet_from >= late.quiet_s
        if quiet or now - t_start >= late.hold_timeout_s:
            hold = LateHold(t_start, now - t_start, worst_s, quiet)
            late.held(hold)
            return hold


async def hold_or_stop(ex: MotionExecutor) -> bool:
    """After the late stop that made lateness repeated, the arm braked and still: hold until
    on time. True: carry on (re-plan the move). False: stop here; a hold that never saw quiet
    has tripped the WATCHDOG stop with the figures."""
    hold = await hold_until_on_time(ex)
    if hold is None:
        return False
    if not hold.quiet:
        t_s = ex.clock.now_s()
        ex.latch.trip(StopReason.WATCHDOG, t_s, ex.late.abort_reason(t_s, hold))
        return False
    return True
