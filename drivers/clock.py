"""The clock a driver needs, as a structural protocol (hapex's clocks satisfy it)."""

from __future__ import annotations

from typing import Protocol


class ClockLike(Protocol):
    """Monotonic time in seconds and an awaitable absolute-deadline sleep."""

    def now_s(self) -> float: ...

    async def sleep_until(self, t_s: float) -> None: ...
