"""One clock for the runtime: the real monotonic clock, or a deterministic simulated one.

Both satisfy ``drivers.clock.ClockLike``: ``now_s()`` and ``await sleep_until(t_s)``.

The simulated clock runs inside an ordinary asyncio loop. Sleepers park on futures in a heap;
a driver task (:meth:`SimClock.run`) advances time to the earliest deadline only when every
other task is blocked (the loop's ready queue is empty), so the outcome does not depend on
wall-clock timing: same inputs and seed, same run. It runs as fast as the CPU allows.
"""

from __future__ import annotations

import asyncio
import heapq
import itertools
import sys
import time
from abc import ABC, abstractmethod
from collections.abc import Awaitable, Callable
from typing import TypeVar

T = TypeVar("T")


class Clock(ABC):
    """Time source of a run."""

    simulated: bool = False

    @abstractmethod
    def now_s(self) -> float: ...

    @abstractmethod
    async def sleep_until(self, t_s: float) -> None: ...

    async def sleep(self, dt_s: float) -> None:
        await self.sleep_until(self.now_s() + max(0.0, dt_s))

    @abstractmethod
    def run(self, main: Awaitable[T]) -> T:
        """Run ``main`` to completion on this clock (creates the event loop)."""


# How long a thread may hold the GIL while another waits for it (CPython's default is 5 ms).
# On the real clock the control loop, the Kinova pacing thread and the writer threads share
# it; 1 ms lets a waking loop or pacing cycle in within a millisecond of a busy thread.
REAL_TIME_SWITCH_INTERVAL_S = 0.001


class RealClock(Clock):
    """``time.monotonic``; sleeps to absolute deadlines so periodic loops do not drift.

    :meth:`run` lowers the interpreter's thread switch interval to
    :data:`REAL_TIME_SWITCH_INTERVAL_S` for the run (restored afterwards) and finds whether the
    loop's thread may use ``SCHED_FIFO`` (:mod:`hapex.runtime.realtime`): :attr:`scheduling`
    says what the run got, and each move holds that policy while it runs
    (:func:`hapex.runtime.realtime.realtime_while`); at rest the thread runs under the normal
    policy."""

    def __init__(self) -> None:
        from hapex.runtime.realtime import Scheduling

        self.scheduling: Scheduling | None = None

    def now_s(self) -> float:
        return time.monotonic()

    async def sleep_until(self, t_s: float) -> None:
        delay = t_s - time.monotonic()
        if delay > 0:
            await asyncio.sleep(delay)
        else:
            await asyncio.sleep(0)

    def run(self, main: Awaitable[T]) -> T:
        async def _wrap() -> T:
            return await main

        from hapex.runtime.realtime import probe

        previous = sys.getswitchinterval()
        sys.setswitchinterval(min(previous, REAL_TIME_SWITCH_INTERVAL_S))
        try:
            self.scheduling = probe()
            return asyncio.run(_wrap())
        finally:
            sys.setswitchinterval(previous)


class _Timer:
    """A plain callback due at a simulated instant (:meth:`SimClock.call_at`)."""

    __slots__ = ("fn",)

    def __init__(self, fn: Callable[[], None]) -> None:
        self.fn = fn

    def cancelled(self) -> bool:
        return False


# Callbacks run back to back by the driver before it yields to the loop anyway (I/O, signals).
_DIRECT_CALLS_MAX = 256


class SimClock(Clock):
    """Deterministic discrete-event time for asyncio code.

    ``sleep_until`` never touches the wall clock. Time advances only in :meth:`run`'s driver,
    when no other task can make progress. Sleepers with equal deadlines wake in the order they
    went to sleep.

    :meth:`call_at` schedules a plain callback instead of a sleeping task, for the simulated
    rig's 1 kHz sensor: it runs exactly where a task sleeping until the same instant would run
    (same order among equal deadlines, same place in the loop's queue), without a task switch.
    When it is the only thing due at its instant and nothing else is runnable, the driver calls
    it directly.
    """

    simulated = True

    def __init__(self, start_s: float = 0.0) -> None:
        self._now_s = start_s
        self._loop: asyncio.AbstractEventLoop | None = None
        self._heap: list[tuple[float, int, asyncio.Future[None] | _Timer]] = []
        self._seq = itertools.count()
        # Direct calls left before the driver yields to the loop (see _drive); 0 outside them.
        self._direct_left = 0

    def now_s(self) -> float:
        return self._now_s

    async def sleep_until(self, t_s: float) -> None:
        if t_s <= self._now_s:
            await asyncio.sleep(0)
            return
        fut: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        heapq.heappush(self._heap, (t_s, next(self._seq), fut))
        await fut

    def call_at(self, t_s: float, fn: Callable[[], None]) -> None:
        """Run ``fn()`` at simulated time ``t_s`` where a task that called
        ``sleep_until(t_s)`` now would resume. ``fn`` must not raise."""
        if t_s <= self._now_s:
            asyncio.get_running_loop().call_soon(fn)  # as sleep(0) would resume the task
            return
        heapq.heappush(self._heap, (t_s, next(self._seq), _Timer(fn)))

    def run_next_now(self, t_s: float) -> bool:
        """From a callback the driver calls directly (:meth:`call_at`'s lone callbacks): when
        a callback scheduled now at ``t_s`` would be the very next thing the driver runs, and
        run directly (nothing runnable, nothing else due at or before ``t_s``, direct calls
        left), advance the clock to ``t_s`` and return True: the caller runs it itself, at the
        same instant and in the same order, without the heap. False otherwise (then schedule
        it with :meth:`call_at`)."""
        if self._direct_left <= 0 or t_s <= self._now_s:
            return False
        heap = self._heap
        if heap and heap[0][0] <= t_s:
            return False
        if getattr(self._loop, "_ready", True):
            return False
        self._direct_left -= 1
        self._now_s = t_s
        return True

    async def _drive(self, main_task: asyncio.Task[T]) -> None:
        loop = asyncio.get_running_loop()
        self._loop = loop
        heap = self._heap
        while not main_task.done():
            # Let every runnable callback run before time moves on.
            while getattr(loop, "_ready", None):
                await asyncio.sleep(0)
            if main_task.done():
                break
            while heap and heap[0][2].cancelled():
                heapq.heappop(heap)
            if not heap:
                # Nothing scheduled on simulated time: someone waits on real I/O or an event.
                await asyncio.sleep(0.001)
                continue
            # A lone callback with nothing else runnable: call it here, and the next one too
            # while that stays true (exactly what the loop would run, in the same order).
            # A callback may go on to its own next instant itself (run_next_now) while that
            # stays true: each such run counts as a direct call.
            self._direct_left = _DIRECT_CALLS_MAX
            ran = False
            while (
                self._direct_left > 0
                and isinstance(heap[0][2], _Timer)
                and not getattr(loop, "_ready", True)
                and (len(heap) == 1 or _next_after(heap) > heap[0][0])
            ):
                t_s, _, timer = heapq.heappop(heap)
                self._now_s = max(self._now_s, t_s)
                self._direct_left -= 1
                ran = True
                try:
                    timer.fn()  # type: ignore[union-attr]
                except BaseException:
                    self._direct_left = 0
                    raise
                while heap and heap[0][2].cancelled():
                    heapq.heappop(heap)
                if not heap:
                    break
            self._direct_left = 0
            if ran:
                continue
            t_s, _, item = heapq.heappop(heap)
            self._now_s = max(self._now_s, t_s)
            _wake(loop, item)
            # Wake every sleeper due at the same instant in this step.
            while heap and heap[0][0] <= self._now_s:
                _, _, other = heapq.heappop(heap)
                if not other.cancelled():
                    _wake(loop, other)
            await asyncio.sleep(0)

    def run(self, main: Awaitable[T]) -> T:
        async def _wrap() -> T:
            task: asyncio.Task[T] = asyncio.ensure_future(main)
            driver = asyncio.ensure_future(self._drive(task))
            try:
                return await task
            finally:
                driver.cancel()
                try:
                    await driver
                except asyncio.CancelledError:
                    pass

        return asyncio.run(_wrap())


def _wake(loop: asyncio.AbstractEventLoop, item: asyncio.Future[None] | _Timer) -> None:
    if isinstance(item, _Timer):
        loop.call_soon(item.fn)
    else:
        item.set_result(None)


def _next_after(heap: list[tuple[float, int, asyncio.Future[None] | _Timer]]) -> float:
    """The earliest deadline after the heap's first entry."""
    if len(heap) == 2:
        return heap[1][0]
    return min(heap[1][0], heap[2][0])
