"""The garbage collector kept out of the control loop on the real clock, and off the run's
kept data on both clocks.

A generation-2 collection of the explorer's heap takes tens of milliseconds (49-73 ms measured
on the 2-core benchmark machine), longer than the 30 ms the watchdog allows a step to start
late. So, on the real clock: :func:`freeze_after_setup` moves everything built during set-up
(models, reach tables, scenes) into the permanent generation, which no collection scans again,
and :func:`paused_while_moving` disables automatic collection while a move runs; it is
re-enabled when the move returns with the arm at rest, where the next allocation-triggered
collection then runs. On the simulated clock (which waits for computation) neither applies.

On both clocks, :func:`freeze_after_move` moves what is alive at the end of each move into the
permanent generation too: mostly the run's force samples and trajectory, kept until the run's
files are written (1.4 million samples on a 10x10x6 run), which every full collection would
otherwise scan again: 14 full collections of 0.02-0.75 s each, 3.6 s of a 78 s `--fast`
10x10x6 run (BENCHMARKS.md section 7, seventh session). Garbage with reference cycles that is
alive at that moment (an exception's traceback, a finished task) is then freed only at
:func:`thaw_after_run`, when the rig stops and everything frozen returns to the collector.
None of it changes a number: the collector frees memory only.
"""

from __future__ import annotations

import gc
from collections.abc import Iterator
from contextlib import contextmanager


def freeze_after_setup(real_clock: bool) -> None:
    """Collect once, then freeze the survivors (set-up data lives for the whole run)."""
    if real_clock:
        gc.collect()
        gc.freeze()


@contextmanager
def paused_while_moving(real_clock: bool) -> Iterator[None]:
    """No automatic collection inside the block (a move); nested blocks are fine."""
    if not real_clock or not gc.isenabled():
        yield
        return
    gc.disable()
    try:
        yield
    finally:
        gc.enable()


def freeze_after_move() -> None:
    """Everything alive now joins the permanent generation (no collection scans it again)."""
    gc.freeze()


def thaw_after_run() -> None:
    """The run is over: everything frozen is the collector's again."""
    gc.unfreeze()
