"""Contact detection on every force sample, as it arrives (not at the next control step).

The sample is compensated (calibrated offset and the stick's weight at the current orientation
removed), then compared with the thresholds: lateral above 2 N or axial above 4 N trips the
latched stop, whose listeners command zero velocity synchronously inside this call.

Before any threshold, the sample itself is judged (:mod:`hapex.runtime.sample_faults`): a
status word flagging a DAQ or sensor error, or a force that is not a finite number, trips a
sensor-fault stop whatever the monitor's mode, and such a sample never counts as fresh (the
control loop's sample-age check sees the stream as stale). An overload flag means a force beyond
the sensor's range: a contact in any mode that watches force.

Modes (:class:`MonitorMode`): ``CONTACT`` (probes, transits, jogs: the contact thresholds),
``CEILING`` (retracts: the stick may still press on what it touched, so only a force whose
magnitude exceeds the profile's retract limit, or the magnitude the retract began with plus a
threshold, stops the arm: a snag on the way back), ``OFF`` (after a contact, until the next move).

A retract that begins with the sensor over its range (a touch at transit speed, pressed past
the capacity before the arm came to rest) reads "overload" while it unloads: that is tolerated
until the tip has backed out by the travel since the contact was detected plus
``retract_overload_margin_m``; the force there was at the threshold, so an overload beyond it
is a snag. Without a tip position no overload is tolerated (the stop stays the safe answer).

Per contact, from its first sample over threshold until the stick is free again (the
compensated force back under half of both thresholds, or the next move armed for contact), the
largest lateral and axial force are kept (:attr:`ContactMonitor.peaks_n`): two comparisons
per sample.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from math import isfinite

import numpy as np

from drivers.optoforce.sensor import ForceSample
from hapex.config import ContactConfig
from hapex.core.control import StopReason
from hapex.runtime.sample_faults import sample_fault
from hapex.runtime.stop import StopLatch

Compensator = Callable[[ForceSample], tuple[float, float, float]]


def raw_forces(sample: ForceSample) -> tuple[float, float, float]:
    return (sample.fx_n, sample.fy_n, sample.fz_n)


class MonitorMode(str, Enum):
    CONTACT = "contact"
    CEILING = "ceiling"
    OFF = "off"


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


# A lateral force whose square is under the threshold's square times this is under the
# threshold whatever the rounding (hypot and the squares are exact to a few 1e-16): the hot
# path then needs no hypot for it.
_SCREEN = 1.0 - 1e-9


def _clearly_under_lateral(f: tuple[float, float, float], threshold_n: float) -> bool:
    x, y = f[0], f[1]
    return threshold_n > 0.0 and x * x + y * y < threshold_n * threshold_n * _SCREEN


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
        self.mode = MonitorMode.CONTACT
        self.last_force_n: tuple[float, float, float] = (0.0, 0.0, 0.0)
        # Host time of the last valid sample (a faulty one does not count).
        self.last_sample_t_s: float | None = None
        self.samples = 0
        self.faulty_samples = 0
        self.events: list[ContactEvent] = []
        # Per event: (largest lateral N, largest axial N) from its first sample until free.
        self.peaks_n: list[tuple[float, float]] = []
        self._peak_open = False
        self.over_threshold = False
        self.overloaded = False  # the last valid sample flagged a force beyond the range
        # A retract begun overloaded: (tip at its start, the travel over which an overload is
        # the contact unloading); None otherwise.
        self._unload: tuple[np.ndarray, float] | None = None
        self.overload_unload_samples = 0
        # The retract limit (CEILING mode), set by :meth:`watch_retract`.
        self.ceiling_n = cfg.retract_limit_n

    # -- modes ------------------------------------------------------------------------------
    @property
    def armed(self) -> bool:
        """True while contact thresholds stop the arm."""
        return self.mode is MonitorMode.CONTACT

    @armed.setter
    def armed(self, value: bool) -> None:
        if value:
            self._peak_open = False  # a new move: the last contact is over
        self.mode = MonitorMode.CONTACT if value else MonitorMode.OFF

    def watch_retract(self) -> None:
        """CEILING mode for a retract. The limit is on the force's magnitude (the direction may
        turn as the stick leaves what it pressed on): the profile's retract limit, or, when the
        stick pressed harder, the larger of the magnitude now and the contact's peak so far
        (while the stick has not come free of it), plus the lateral threshold."""
        now_n = float(np.linalg.norm(self.last_force_n))
        if self._peak_open and self.peaks_n:
            # Still on the contact: the stick pressed this hard already (the stop's overtravel;
            # the arm settling as it starts back may press it there again), so a snag is a
            # force beyond that.
            now_n = max(now_n, float(np.hypot(*self.peaks_n[-1])))
        self.ceiling_n = max(self.cfg.retract_limit_n, now_n + self.cfg.lateral_threshold_n)
        self.mode = MonitorMode.CEILING
        self._unload = None
        start = self.tip_position() if self.overloaded else None
        if start is not None:
            start_m = np.asarray(start, dtype=float)
            detected = self.events[-1].tip_m if self.events else None
            travel_m = 0.0 if detected is None else float(np.linalg.norm(start_m - detected))
            self._unload = (start_m, travel_m + self.cfg.retract_overload_margin_m)

    def _unloading(self) -> bool:
        """An overload now is the retract's own contact unloading (see the module)."""
        if self._unload is None:
            return False
        tip = self.tip_position()
        if tip is None:
            return False
        start_m, allowed_m = self._unload
        if float(np.linalg.norm(np.asarray(tip, dtype=float) - start_m)) <= allowed_m:
            return True
        self._unload = None  # backed out past it: any later overload is a snag
        return False

    def arm_for_move(self, retract: bool) -> None:
        """The mode of a move: CEILING for a retract, CONTACT for every other move."""
        if retract:
            self.watch_retract()
        else:
            self.armed = True

    # -- samples ----------------------------------------------------------------------------
    def on_sample(self, sample: ForceSample) -> ContactEvent | None:
        t0 = time.perf_counter()
        f = self.compensate(sample)
        if sample.status or not (
            isfinite(sample.fx_n) and isfinite(sample.fy_n) and isfinite(sample.fz_n)
            and isfinite(f[0]) and isfinite(f[1]) and isfinite(f[2])
        ):  # fmt: skip
            problem = sample_fault(sample, f)  # None for a clear status and finite forces
            if problem is not None:
                self.faulty_samples += 1
                if not self._holding_sensor_fault():
                    self.latch.trip(StopReason.SENSOR_FAULT, sample.t_s, problem)
                return None
        self.last_force_n = f
        self.last_sample_t_s = sample.t_s
        self.samples += 1
        cfg = self.cfg
        lateral: float | None
        if self._peak_open or not _clearly_under_lateral(f, cfg.lateral_threshold_n):
            over, lateral, axial = classify_force(f, cfg)
        else:  # the same verdict as classify_force; the lateral force only when it is used
            lateral = None
            axial = abs(f[2])
            over = axial > cfg.axial_threshold_n
        overload = sample.status != 0 and _overloaded(sample.status)
        self.overloaded = overload
        self.over_threshold = over or overload
        if self._peak_open:
            assert lateral is not None
            self._track_peak(lateral, axial)
        if self.mode is MonitorMode.OFF:
            return None
        if self.mode is MonitorMode.CEILING:
            c = self.ceiling_n
            if overload and self._unloading():
                self.overload_unload_samples += 1
                return None
            if (
                not overload
                and c > 0.0
                and f[0] * f[0] + f[1] * f[1] + f[2] * f[2] < c * c * _SCREEN
            ):
                return None  # the magnitude is under the limit whatever the rounding
            magnitude = float(np.linalg.norm(f))
            if not (overload or magnitude > self.ceiling_n):
                return None
            if lateral is None:
                lateral = classify_force(f, cfg)[1]
            detail = f"force during retract {magnitude:.2f} N (lateral {lateral:.2f} N, axial " + (
                f"{axial:.2f} N) beyond the sensor's range"
                if overload
                else f"{axial:.2f} N) over the limit {self.ceiling_n:.1f} N"
            )
            self.latch.trip(StopReason.RETRACT_FORCE, sample.t_s, detail)
            self.mode = MonitorMode.OFF
            return None
        if not (over or overload):
            return None
        if lateral is None:
            lateral = classify_force(f, cfg)[1]
        detail = f"lateral {lateral:.2f} N, axial {axial:.2f} N" + (
            " (sensor overload)" if overload else ""
        )
        self.latch.trip(StopReason.CONTACT, sample.t_s, detail)
        reaction = time.perf_counter() - t0
        event = ContactEvent(
            sample.t_s, sample.counter, lateral, axial, self.tip_position(), reaction
        )
        self.events.append(event)
        self.peaks_n.append((lateral, axial))
        self._peak_open = True
        self.mode = MonitorMode.OFF  # one contact per move; re-armed by the next move
        return event

    def _track_peak(self, lateral: float, axial: float) -> None:
        lat_pk, ax_pk = self.peaks_n[-1]
        if lateral > lat_pk or axial > ax_pk:
            self.peaks_n[-1] = (max(lat_pk, lateral), max(ax_pk, axial))
        if (
            lateral < 0.5 * self.cfg.lateral_threshold_n
            and axial < 0.5 * self.cfg.axial_threshold_n
        ):
            self._peak_open = False  # the stick is free again

    def _holding_sensor_fault(self) -> bool:
        """A sensor fault already latched (one trip per fault, not one per sample)."""
        ev = self.latch.event
        return ev is not None and ev.reason is StopReason.SENSOR_FAULT


def _overloaded(status: int) -> bool:
    from drivers.optoforce.status import Status

    return Status.decode(status).overloaded
