"""The force-sensor interface: an async stream of timestamped samples in the sensor frame.

Sensor frame: z along the stick axis (axial), x and y lateral. Forces in newtons.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import AsyncIterator
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class ForceSample:
    """One DAQ sample.

    ``t_s`` is the host time (on the runtime's clock) at which the sample arrived;
    ``raw_counts`` the undecoded counts when the source has them.
    """

    t_s: float
    counter: int
    status: int
    fx_n: float
    fy_n: float
    fz_n: float
    raw_counts: tuple[int, int, int] | None = None

    @property
    def lateral_n(self) -> float:
        return float((self.fx_n**2 + self.fy_n**2) ** 0.5)

    @property
    def axial_n(self) -> float:
        return abs(self.fz_n)


class ForceSensor(ABC):
    """A source of :class:`ForceSample` values."""

    @abstractmethod
    async def open(self) -> None:
        """Connect and configure the device (rate, filter)."""

    @abstractmethod
    async def close(self) -> None:
        """Stop streaming and release the device; safe to call twice."""

    @abstractmethod
    def samples(self) -> AsyncIterator[ForceSample]:
        """Samples as they arrive. Raises ``drivers.errors.StaleStream`` when none arrive."""

    async def __aenter__(self) -> ForceSensor:
        await self.open()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()
