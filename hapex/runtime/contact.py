"""Contact detection on every force sample, as it arrives (not at the next control step).

The sample is compensated (calibrated offset and the stick's weight at the current orientation
removed), then compared with the thresholds: lateral above 2 N or axial above 4 N trips the
latched stop, whose listeners command zero velocity synchronously inside this call.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from drivers.optoforce.sensor import ForceSample
from hapex.config import ContactConfig
from hapex.core.control import StopReason
from hapex.runtime.stop import StopLatch

Compensator = Callable[[ForceSample], tuple[float, float, float]]


def raw_forces(sample: ForceSample) -> tuple[float, float, float]:
    return (sample.fx_n, sample.fy_n, sample.fz_n)


@dataclass(frozen=True)
class ContactEvent:
    """A contact: when the over-threshold sample arrived, what it read, how fast we reacted."""

    t_s: float
    counter: int
    lateral_n: float
    axial_n: float
    tip_m: tuple[float, float, float] | None
    reaction_wall_s: float


def classify_force(f: tuple[float, float, float], cfg: ContactConfig) -> tuple[bool, float, float]:
    """(over threshold, lateral N, axial N) of a compensated sensor-frame force."""
    lateral = float(np.hypot(f[0], f[1]))
    axial = abs(f[2])
    return (lateral > cfg.lateral_threshold_n or axial > cfg.axial_threshold_n), lateral, axial


class ContactMonitor:
    def __init__(
        self,
        cfg: ContactConfig,
        latch: StopLatch,
        compensate: Compensator = raw_forces,
        tip_position: Callable[[], tuple[float, float, float] | None] = lambda: None,
    ) -> None:
        self.cfg = cfg
        self.latch = latch
        self.compensate = compensate
        self.tip_position = tip_position
        self.armed = True
        self.last_force_n: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.last_sample_t_s: float | None = None
        self.samples = 0
        self.events: list[ContactEvent] = []
        self.over_threshold = False

    def on_sample(self, sample: ForceSample) -> ContactEvent | None:
        t0 = time.perf_counter()
        f = self.compensate(sample)
        self.last_force_n = f
        self.last_sample_t_s = sample.t_s
        self.samples += 1
        over, lateral, axial = classify_force(f, self.cfg)
        self.over_threshold = over
        if not (over and self.armed):
            return None
        detail = f"lateral {lateral:.2f} N, axial {axial:.2f} N"
        self.latch.trip(StopReason.CONTACT, sample.t_s, detail)
        reaction = time.perf_counter() - t0
        event = ContactEvent(
            sample.t_s, sample.counter, lateral, axial, self.tip_position(), reaction
        )
        self.events.append(event)
        self.armed = False  # one contact per move; re-armed by the next move
        return event
