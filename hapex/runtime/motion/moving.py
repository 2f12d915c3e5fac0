"""What the control loop's thread holds while a move runs on the real clock.

- No automatic garbage collection (:func:`hapex.runtime.motion.collector.paused_while_moving`).
- The real-time scheduling policy where the run may use it
  (:func:`hapex.runtime.realtime.realtime_while`); at rest, where the explorer plans, the
  thread runs under the normal policy.

On the simulated clock (which waits for computation) neither applies. On both, what is alive
when the move ends joins the collector's permanent generation
(:func:`hapex.runtime.motion.collector.freeze_after_move`).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from hapex.runtime.clock import Clock
from hapex.runtime.motion.collector import freeze_after_move, paused_while_moving
from hapex.runtime.realtime import realtime_while


@contextmanager
def moving(clock: Clock) -> Iterator[None]:
    """The block is a move: see the module's text. Nested blocks are fine."""
    if clock.simulated:
        try:
            yield
        finally:
            freeze_after_move()
        return
    with paused_while_moving(True), realtime_while(getattr(clock, "scheduling", None)):
        try:
            yield
        finally:
            freeze_after_move()  # before the collector is enabled again
