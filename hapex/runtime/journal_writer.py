"""The map journal written from its own thread, so an fsync never stalls the control loop.

Each ``fsync`` of the journal costs 5-17 ms on the benchmark machine, and classifications happen
inside the control step (a blended probe classifies the cells it passes). :class:`JournalWriter`
takes each change at once (a queue put) and a writer thread appends and fsyncs it, in order.
:meth:`close` drains the queue before it returns, so an ordinary end, Ctrl-C or a fault loses
nothing; only a kill or power loss in the few milliseconds between the classification and its
fsync can lose the last line, as it could between a write and its fsync before. A write that
fails is raised on the next :meth:`append` or at :meth:`close`.
"""

from __future__ import annotations

import queue
import threading

from hapex.core.map import MapChange
from hapex.mapio import Journal
from hapex.runtime.realtime import SchedulingSource, helper_policy

_STOP = object()


class JournalWriter:
    """Appends to ``journal`` from a writer thread; same ``append``/``close`` as the journal."""

    def __init__(self, journal: Journal, scheduling: SchedulingSource | None = None) -> None:
        self.journal = journal
        # Real time below the loop where the run has it (hapex.runtime.realtime.helper_policy);
        # asked at each change until the run knows it (the clock finds it when it starts).
        self._scheduling = scheduling
        self._queue: queue.SimpleQueue[object] = queue.SimpleQueue()
        self.error: BaseException | None = None
        self.written = 0
        self._thread = threading.Thread(target=self._run, name="hapex-journal", daemon=True)
        self._thread.start()

    def append(self, change: MapChange) -> None:
        if self.error is not None:
            raise self.error
        self._queue.put(change)

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if self._scheduling is not None:
                got = self._scheduling()
                if got is not None:
                    helper_policy(got)
                    self._scheduling = None
            if item is _STOP:
                return
            if self.error is not None:
                continue
            try:
                self.journal.append(item)  # type: ignore[arg-type]
                self.written += 1
            except BaseException as e:  # noqa: BLE001 - kept for the owner, raised at close
                self.error = e

    def close(self) -> None:
        """Write everything queued, then close the journal; raise a failed write."""
        if self._thread.is_alive():
            self._queue.put(_STOP)
            self._thread.join()
        self.journal.close()
        if self.error is not None:
            raise self.error
