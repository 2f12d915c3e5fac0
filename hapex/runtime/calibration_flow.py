"""The guided force-sensor calibration: what the operator does, what the flow measures.

Steps (each reported through ``say``): tare at rest and the noise floor; the "confused sensor"
check (with the instruction to compress the dome, and a re-measure); the at-rest reading in
each calibration orientation; the least-squares weight and offset; the check that the contact
thresholds sit well above the calibrated noise. The result is a
:class:`hapex.core.calibration.Calibration`; writing it is the caller's job.

Samples are read continuously by a background task for the whole flow (as the runtime does),
so the sensor stream never stalls while the operator moves the tool, and each measurement only
uses samples stamped after the tool settled.
"""

from __future__ import annotations

import asyncio
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from drivers.clock import ClockLike
from drivers.errors import DriverError
from drivers.optoforce.sensor import ForceSample, ForceSensor
from hapex.core.calibration import (
    Calibration,
    ConfusionCheck,
    NoiseFloor,
    OrientationReading,
    WeightFit,
    check_thresholds,
    detect_confused,
    fit_weight,
    noise_floor,
)
from hapex.errors import HardwareError
from hapex.runtime.orientation import OrientationSource

Say = Callable[[str], None]


class SensorConfused(HardwareError):
    """The sensor still reports a large false force at rest after the dome was compressed."""


@dataclass(frozen=True)
class FlowSettings:
    rest_s: float = 2.0  # at-rest window for tare and noise floor
    hold_s: float = 1.0  # averaging window per orientation
    lateral_threshold_n: float = 2.0
    axial_threshold_n: float = 4.0
    stick_weight_n: float = 0.0  # expected (profile), for the plausibility report
    preload_allowance_n: float = 3.0  # the stick cap's axial preload on the dome, at most
    max_confused_attempts: int = 3
    sample_timeout_s: float = 10.0


class SampleRecorder:
    """Reads a sensor's samples in the background and hands out windows of them."""

    def __init__(self, sensor: ForceSensor, clock: ClockLike, maxlen: int = 20000) -> None:
        self.sensor = sensor
        self.clock = clock
        self._buf: deque[ForceSample] = deque(maxlen=maxlen)
        self._event = asyncio.Event()
        self._error: BaseException | None = None
        self._task: asyncio.Task[None] | None = None

    async def __aenter__(self) -> SampleRecorder:
        self._task = asyncio.ensure_future(self._run())
        return self

    async def __aexit__(self, *exc: object) -> None:
        if self._task is not None:
            self._task.cancel()
            try:
                await self._task
            except (asyncio.CancelledError, DriverError):
                pass

    async def _run(self) -> None:
        try:
            async for s in self.sensor.samples():
                self._buf.append(s)
                self._event.set()
        except asyncio.CancelledError:
            raise
        except BaseException as e:  # the stream's fault is the flow's fault
            self._error = e
            self._event.set()

    async def window(self, duration_s: float, timeout_s: float) -> list[ForceSample]:
        """Samples stamped in [now, now + duration_s)."""
        t0 = self.clock.now_s()
        t1 = t0 + duration_s
        give_up = t0 + timeout_s
        while True:
            if self._error is not None:
                raise self._error
            if self._buf and self._buf[-1].t_s >= t1:
                got = [s for s in self._buf if t0 <= s.t_s < t1]
                if got:
                    return got
                # Nothing stamped inside the window (the process was not run for longer than
                # it: a loaded machine; the fit then crashed on an empty mean): measure again.
                t0 = self.clock.now_s()
                t1 = t0 + duration_s
            if self.clock.now_s() > give_up:
                raise HardwareError(f"no samples from the sensor within {timeout_s:g} s")
            self._event.clear()
            waiter = asyncio.ensure_future(self._event.wait())
            timer = asyncio.ensure_future(self.clock.sleep_until(self.clock.now_s() + 0.05))
            await asyncio.wait({waiter, timer}, return_when=asyncio.FIRST_COMPLETED)
            waiter.cancel()
            timer.cancel()


def _forces(samples: list[ForceSample]) -> np.ndarray:
    return np.array([(s.fx_n, s.fy_n, s.fz_n) for s in samples], dtype=float)


@dataclass(frozen=True)
class FlowResult:
    calibration: Calibration
    noise: NoiseFloor
    fit: WeightFit
    confusion: ConfusionCheck


async def run_calibration(
    sensor: ForceSensor,
    source: OrientationSource,
    clock: ClockLike,
    serial: str,
    settings: FlowSettings = FlowSettings(),
    say: Say = print,
    previous: Calibration | None = None,
    sensitivity_model: str = "",
    created_utc: str = "",
) -> FlowResult:
    """Run the guided calibration on an open ``sensor``."""
    orientations = source.orientations
    async with SampleRecorder(sensor, clock) as rec:
        # 1. Tare at rest + noise floor, with the confused-sensor check.
        rest_pose = orientations[0]
        for attempt in range(1, settings.max_confused_attempts + 1):
            R0 = await source.hold(rest_pose, "step 1 (tare at rest)")
            say(f"step 1: measuring at rest for {settings.rest_s:g} s; do not touch the stick")
            rest = _forces(await rec.window(settings.rest_s, settings.sample_timeout_s))
            noise = noise_floor(rest)
            expected = previous.expected_rest_n(R0) if previous is not None else None
            allowance_n = settings.stick_weight_n + settings.preload_allowance_n
            confusion = detect_confused(noise.mean_n, expected, stick_weight_n=allowance_n)
            say(
                "  at rest: mean ({:+.3f}, {:+.3f}, {:+.3f}) N; noise std ({:.3f}, {:.3f}, "
                "{:.3f}) N; peak lateral {:.3f} N, axial {:.3f} N over {} samples".format(
                    *noise.mean_n,
                    *noise.std_n,
                    noise.lateral_peak_n,
                    noise.axial_peak_n,
                    noise.samples,
                )
            )
            if not confusion.confused:
                break
            say(f"  CONFUSED SENSOR: {confusion.instruction}")
            if attempt == settings.max_confused_attempts:
                raise SensorConfused(
                    f"sensor still confused after {attempt} attempts: {confusion.instruction}"
                )
            await source.compress_dome()
        # 2. Orientations.
        say(
            f"step 2: the stick's weight, measured in {len(orientations)} orientations "
            f"({settings.hold_s:g} s each, at rest)"
        )
        readings = []
        for k, pose in enumerate(orientations, start=1):
            R = await source.hold(pose, f"step 2.{k}/{len(orientations)} ({pose.name})")
            f = _forces(await rec.window(settings.hold_s, settings.sample_timeout_s))
            m = f.mean(axis=0)
            readings.append(OrientationReading.of(R, m, len(f)))
            say(f"  {pose.name}: mean ({m[0]:+.3f}, {m[1]:+.3f}, {m[2]:+.3f}) N")
    # 3. Fit.
    fit = fit_weight(readings)
    say(
        "step 3: stick weight {:.3f} N (base frame ({:+.3f}, {:+.3f}, {:+.3f}) N; expected {:.3f} "
        "N from the profile), offset ({:+.3f}, {:+.3f}, {:+.3f}) N; fit residual rms {:.3f} N, "
        "max {:.3f} N".format(
            fit.weight_n,
            *fit.weight_base_n,
            settings.stick_weight_n,
            *fit.offset_sensor_n,
            fit.residual_rms_n,
            fit.residual_max_n,
        )
    )
    # 4. Thresholds.
    check = check_thresholds(
        noise, fit.residual_max_n, settings.lateral_threshold_n, settings.axial_threshold_n
    )
    for line in check.lines():
        say(f"step 4: {line}")
    if not check.ok:
        say(
            "  WARNING: the contact thresholds sit too close to the at-rest signal: expect false "
            "contacts. Check the mounting (loose stick, vibration) or raise the thresholds."
        )
    cal = Calibration(
        sensor_serial=serial,
        offset_sensor_n=fit.offset_sensor_n,
        weight_base_n=fit.weight_base_n,
        noise_std_n=noise.std_n,
        noise_peak_n=noise.peak_n,
        residual_rms_n=fit.residual_rms_n,
        lateral_threshold_n=settings.lateral_threshold_n,
        axial_threshold_n=settings.axial_threshold_n,
        lateral_margin_ratio=check.lateral_ratio,
        axial_margin_ratio=check.axial_ratio,
        orientations=fit.orientations,
        sensitivity_model=sensitivity_model,
        created_utc=created_utc,
    )
    return FlowResult(cal, noise, fit, confusion)
