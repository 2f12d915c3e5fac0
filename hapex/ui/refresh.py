"""A rich live display redrawn from a thread of the run's own.

Rich's automatic refresh draws from a thread it starts under the normal scheduling policy. A
redraw of the explore panel of a 10x10x6 grid costs 16.5 ms p50, 71.7 ms p99 of Python
(measured niced at load ~3, BENCHMARKS.md section 7), four times a second, holding the
interpreter's lock between switches; preempted by an ordinary process while it holds the lock,
that thread makes the waking control loop wait (the priority inversion of
:mod:`hapex.runtime.realtime`). Here the display is refreshed by its own thread, which takes
the run's helper policy (:func:`hapex.runtime.realtime.helper_policy`) once the run has found
its scheduling.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from rich.console import Console, RenderableType
from rich.live import Live

from hapex.runtime.realtime import SchedulingSource, helper_policy


@contextmanager
def live_display(
    render: Callable[[], RenderableType],
    console: Console,
    refresh_hz: float,
    scheduling: SchedulingSource | None = None,
    transient: bool = False,
) -> Iterator[Live]:
    """A :class:`rich.live.Live` around the block, redrawn ``refresh_hz`` times a second."""
    live = Live(get_renderable=render, console=console, auto_refresh=False, transient=transient)
    stop = threading.Event()

    def run() -> None:
        source = scheduling
        while not stop.wait(1.0 / refresh_hz):
            if source is not None:
                got = source()
                if got is not None:
                    helper_policy(got)
                    source = None
            live.refresh()

    with live:
        thread = threading.Thread(target=run, name="hapex-live", daemon=True)
        thread.start()
        try:
            yield live
        finally:
            stop.set()
            thread.join()
