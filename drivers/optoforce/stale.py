"""Stale-stream detection: no valid sample within a deadline raises :class:`StaleStream`.

The deadline runs on the caller's clock (``ClockLike``), so it works on the simulated clock as
well as on the real one. The runtime stops motion when it sees the exception.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import AsyncIterator
from typing import Any, TypeVar

from drivers.clock import ClockLike
from drivers.errors import StaleStream

T = TypeVar("T")


class MonotonicClock:
    """The wall clock as a ``ClockLike`` (``time.monotonic``), for the hardware transports."""

    def now_s(self) -> float:
        return time.monotonic()

    async def sleep_until(self, t_s: float) -> None:
        await asyncio.sleep(max(0.0, t_s - time.monotonic()))


async def stale_guard(
    source: AsyncIterator[T], clock: ClockLike, timeout_s: float, what: str = "force sensor"
) -> AsyncIterator[T]:
    """Re-yield ``source``; raise StaleStream when the next item takes longer than ``timeout_s``.

    The deadline restarts after every item. On a stale stream the pending read is cancelled.
    """
    if timeout_s <= 0:
        raise ValueError("timeout_s must be positive")
    it = source.__aiter__()
    while True:
        deadline_s = clock.now_s() + timeout_s
        nxt: asyncio.Future[T] = asyncio.ensure_future(it.__anext__())
        timer: asyncio.Future[None] = asyncio.ensure_future(clock.sleep_until(deadline_s))
        pending: set[asyncio.Future[Any]] = {nxt, timer}
        try:
            await asyncio.wait(pending, return_when=asyncio.FIRST_COMPLETED)
        except BaseException:
            nxt.cancel()
            timer.cancel()
            raise
        timer.cancel()
        if nxt.done():
            try:
                item = nxt.result()
            except StopAsyncIteration:
                return
            yield item
            continue
        nxt.cancel()
        try:
            await nxt
        except (asyncio.CancelledError, StopAsyncIteration):
            pass
        raise StaleStream(f"{what}: no valid sample for {timeout_s * 1000:.0f} ms")
