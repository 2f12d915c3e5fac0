"""The simulated OptoForce sensor of the simulated rig: the DAQ's rate, filter and delay.

The model of the DAQ (what BENCHMARKS.md states as its assumptions):

- the sensor element is read at the DAQ's internal 1 kHz; each element sample is the true force
  on the stick in the sensor frame (z axial along the stick, x and y lateral; from a force
  source, the contact model's contact force plus the stick's weight) plus the stick's vibration
  plus white gaussian noise (``noise_n`` standard deviation per axis at 1 kHz);
- the DAQ's low-pass (``filter_hz``: one of the documented cut-offs 500, 150, 50, 15, 5, 1.5 Hz,
  or 0 for none) is a first-order filter run on every element sample, so noise and vibration
  pass through it as the force does; its delay at low frequencies is ``(1 - a) / a`` ms with
  ``a = 1 - exp(-2 pi f_c / 1 kHz)`` (15 Hz: 10.1 ms, 50 Hz: 2.7 ms, 150 Hz: 0.64 ms, 500 Hz:
  0.05 ms);
- the output rate (``rate_hz``, 1000 / the speed divisor) keeps every n-th filtered sample;
- each output sample reaches the host ``latency_s`` after its element sample (the USB link
  polls every 1 ms);
- the value is quantised to counts through a sensitivity report and passed as the bytes of a
  real 16-byte data frame through the real decoder, so what comes out is what the serial
  driver would deliver, overload flags and saturation included.

Vibration: per lateral axis a sum of three sinusoids (4.7, 11.3, 23.9 Hz) with seeded phases,
bounded so the lateral magnitude never exceeds ``vibration_n`` before the filter. Everything is
deterministic given ``seed`` and a simulated clock.

Faults, injectable at run time (:class:`SimFault`):

- FALSE_OFFSET: a false force added to every reading (default +10 N on z, the thesis's
  "confused sensor"); like the real one it clears when the dome is strongly compressed
  (true axial force above ``compression_reset_n``);
- DROPPED_FRAMES: frames lost with a probability (the counter shows the gap);
- STALE_STREAM: no frames at all (``samples()`` raises StaleStream after a few periods; the
  simulator knows when it sends nothing, so it raises by itself, without a watchdog task per
  sample);
- CORRUPT_BYTES: frames damaged on the wire with a probability (the decoder rejects them);
- STATUS_FAULT: the status word of every frame flags the given faults (sensor not detected,
  sensor failure, DAQ error ...), while the frames keep coming, as a DAQ with a failed sensor
  does.
"""

from __future__ import annotations

import math
from collections.abc import AsyncIterator, Callable
from enum import Enum

import numpy as np

from drivers.clock import ClockLike
from drivers.errors import StaleStream
from drivers.optoforce import sim_fast
from drivers.optoforce.protocol import DataFrame, FrameDecoder, encode_data_frame
from drivers.optoforce.scaling import OMD_20_SE_40N_NOMINAL, SensitivityReport
from drivers.optoforce.sensor import ForceSample, ForceSensor
from drivers.optoforce.status import Fault, encode_status

Vec3 = tuple[float, float, float]
ForceSource = Callable[[float], Vec3]

MAX_RATE_HZ = 1000.0
INTERNAL_RATE_HZ = 1000.0
_VIBRATION_FREQS_HZ = (4.7, 11.3, 23.9)
_VIBRATION_WEIGHTS = (0.5, 0.3, 0.2)
_OVERLOAD_BITS = (Fault.OVERLOAD_FX, Fault.OVERLOAD_FY, Fault.OVERLOAD_FZ)


class SimFault(Enum):
    FALSE_OFFSET = "false offset"
    DROPPED_FRAMES = "dropped frames"
    STALE_STREAM = "stale stream"
    CORRUPT_BYTES = "corrupt bytes"
    STATUS_FAULT = "status fault"


class SimulatedSensor(ForceSensor):
    """A :class:`ForceSensor` fed by ``force_source(t_s) -> (fx_n, fy_n, fz_n)``."""

    def __init__(
        self,
        force_source: ForceSource,
        clock: ClockLike,
        rate_hz: float = 100.0,
        noise_n: float = 0.05,
        vibration_n: float = 0.6,
        seed: int = 0,
        filter_hz: float = 0.0,
        latency_s: float = 0.0,
        report: SensitivityReport = OMD_20_SE_40N_NOMINAL,
        stale_after_periods: int = 5,
        compression_reset_n: float = 15.0,
        serial_number: str = "SIM00000",
    ) -> None:
        if not 0.0 < rate_hz <= MAX_RATE_HZ:
            raise ValueError(f"rate_hz must be in (0, {MAX_RATE_HZ:g}], got {rate_hz}")
        if noise_n < 0 or vibration_n < 0:
            raise ValueError("noise_n and vibration_n must be >= 0")
        if not (math.isfinite(filter_hz) and filter_hz >= 0.0):
            raise ValueError(f"filter_hz must be >= 0 (0: no filter), got {filter_hz}")
        if not (math.isfinite(latency_s) and latency_s >= 0.0):
            raise ValueError(f"latency_s must be >= 0, got {latency_s}")
        self.force_source = force_source
        self.serial_number = serial_number
        self.clock = clock
        self.rate_hz = rate_hz
        self.period_s = 1.0 / rate_hz
        # Element samples per output sample (the speed divisor of the internal 1 kHz rate).
        self.divisor = max(1, round(INTERNAL_RATE_HZ / rate_hz))
        self.filter_hz = filter_hz
        self.latency_s = latency_s
        dt = 1.0 / INTERNAL_RATE_HZ
        self._alpha = 1.0 - math.exp(-2.0 * math.pi * filter_hz * dt) if filter_hz > 0 else 1.0
        self._y: list[float] | None = None  # the filter's state
        self.noise_n = noise_n
        self.vibration_n = vibration_n
        self.report = report
        self.stale_after_s = max(1, stale_after_periods) * self.period_s
        self.compression_reset_n = compression_reset_n
        self._rng = np.random.default_rng(seed)
        self._phases = self._rng.uniform(0.0, 2.0 * math.pi, size=(2, len(_VIBRATION_FREQS_HZ)))
        self.decoder = FrameDecoder()
        self.counter = 0
        self.frames_generated = 0
        self._faults: dict[SimFault, float] = {}
        self._false_offset_n: Vec3 = (0.0, 0.0, 0.0)
        self._status_faults = Fault.NONE
        self._open = False
        self._t0_s = 0.0
        # The fault-free hot path (see _Block): vibration and noise drawn ahead in blocks.
        self._block: sim_fast.Block | None = None
        self._status_clear = encode_status(Fault.NONE)

    # ------------------------------------------------------------------ faults

    @property
    def active_faults(self) -> frozenset[SimFault]:
        return frozenset(self._faults)

    def inject_false_offset(self, offset_n: Vec3 = (0.0, 0.0, 10.0)) -> None:
        """The "confused sensor": a false force on every reading until the dome is compressed."""
        self._false_offset_n = offset_n
        self._faults[SimFault.FALSE_OFFSET] = 1.0

    def drop_frames(self, probability: float = 1.0) -> None:
        self._faults[SimFault.DROPPED_FRAMES] = self._probability(probability)

    def make_stale(self) -> None:
        self._faults[SimFault.STALE_STREAM] = 1.0

    def corrupt_bytes(self, probability: float = 1.0) -> None:
        self._faults[SimFault.CORRUPT_BYTES] = self._probability(probability)

    def report_status(self, faults: Fault) -> None:
        """Flag ``faults`` in the status word of every following frame (the data keeps coming)."""
        self._status_faults = faults
        self._faults[SimFault.STATUS_FAULT] = 1.0

    def clear_fault(self, fault: SimFault | None = None) -> None:
        """Clear one fault, or every fault with None."""
        if fault is None:
            self._faults.clear()
        else:
            self._faults.pop(fault, None)
        if SimFault.FALSE_OFFSET not in self._faults:
            self._false_offset_n = (0.0, 0.0, 0.0)
        if SimFault.STATUS_FAULT not in self._faults:
            self._status_faults = Fault.NONE

    @staticmethod
    def _probability(p: float) -> float:
        if not 0.0 <= p <= 1.0:
            raise ValueError("probability must be in [0, 1]")
        return p

    def _happens(self, fault: SimFault) -> bool:
        p = self._faults.get(fault)
        return p is not None and (p >= 1.0 or self._rng.random() < p)

    # ------------------------------------------------------------------ signal

    def vibration_n_at(self, t_s: float) -> Vec3:
        """The lateral vibration at ``t_s`` (bounded: |(fx, fy)| <= vibration_n)."""
        amp = self.vibration_n / math.sqrt(2.0)
        out = []
        for axis in range(2):
            v = 0.0
            for f, w, ph in zip(_VIBRATION_FREQS_HZ, _VIBRATION_WEIGHTS, self._phases[axis]):
                v += w * math.sin(2.0 * math.pi * f * t_s + ph)
            out.append(amp * v)
        return (out[0], out[1], 0.0)

    @property
    def filter_delay_s(self) -> float:
        """The filter's delay at low frequencies (first order, at the internal rate)."""
        return (1.0 - self._alpha) / self._alpha / INTERNAL_RATE_HZ

    def element_n(self, t_s: float) -> Vec3:
        """The sensor element at ``t_s``: true force, vibration, noise, false offset."""
        self._sync_rng()
        true = self.force_source(t_s)
        if SimFault.FALSE_OFFSET in self._faults and abs(true[2]) >= self.compression_reset_n:
            self.clear_fault(SimFault.FALSE_OFFSET)  # a strong compression resets the sensor
        vib = self.vibration_n_at(t_s)
        off = self._false_offset_n
        if self.noise_n > 0:
            n0, n1, n2 = (float(v) for v in self._rng.normal(0.0, self.noise_n, 3))
        else:
            n0 = n1 = n2 = 0.0
        return (
            true[0] + vib[0] + n0 + off[0],
            true[1] + vib[1] + n1 + off[1],
            true[2] + vib[2] + n2 + off[2],
        )

    def measured_n(self, t_s: float) -> tuple[Vec3, int]:
        """What the DAQ reports for its output sample taken at ``t_s`` (before quantisation),
        and the status: the filter run over every element sample since the last output."""
        self._sync_rng()
        dt = 1.0 / INTERNAL_RATE_HZ
        a = self._alpha
        y = self._y
        for i in range(self.divisor - 1, -1, -1):
            x = self.element_n(t_s - i * dt)
            if y is None:
                y = list(x)
            else:
                y[0] += a * (x[0] - y[0])
                y[1] += a * (x[1] - y[1])
                y[2] += a * (x[2] - y[2])
        assert y is not None
        self._y = y
        f = (y[0], y[1], y[2])
        over = self.report.over_capacity(f)
        faults = self._status_faults
        for bit, o in zip(_OVERLOAD_BITS, over):
            if o:
                faults |= bit
        return f, encode_status(faults)

    # ------------------------------------------------------------------ hot path
    # (drivers/optoforce/sim_fast.py: the same samples, bit for bit)

    def _sync_rng(self) -> None:
        sim_fast.sync_rng(self)

    def _measured_fast(self, k: int, t_elem: float) -> tuple[Vec3, int]:
        return sim_fast.measured_fast(self, k, t_elem)

    def push_to(
        self,
        on_sample: Callable[[ForceSample], None],
        on_end: Callable[[BaseException | None], None],
    ) -> Callable[[], None] | None:
        """The stream of :meth:`samples` as plain callbacks where the clock schedules them
        (``clock.call_at``); None on any other clock. See sim_fast.push_stream."""
        return sim_fast.push_stream(self, on_sample, on_end)

    # ------------------------------------------------------------------ ForceSensor

    async def open(self) -> None:
        self._sync_rng()
        self._open = True
        self._t0_s = self.clock.now_s()

    async def close(self) -> None:
        self._open = False

    def samples(self) -> AsyncIterator[ForceSample]:
        return self._produce()

    async def _produce(self) -> AsyncIterator[ForceSample]:
        k = max(1, math.ceil((self.clock.now_s() - self._t0_s) / self.period_s - 1e-9))
        last_s = self.clock.now_s()  # when the host last got a sample
        while self._open:
            t_elem = self._t0_s + k * self.period_s
            await self.clock.sleep_until(t_elem + self.latency_s)
            k += 1
            if not self._open:
                return
            t_s = self.clock.now_s()
            out = self._output(k - 1, t_elem, t_s)
            for sample in out:
                last_s = t_s
                yield sample
            if not out and t_s - last_s >= self.stale_after_s - 1e-9:
                raise self._stale()

    def _stale(self) -> StaleStream:
        return StaleStream(
            f"simulated sensor: no valid sample for {self.stale_after_s * 1000:.0f} ms"
        )

    def _output(self, k: int, t_elem: float, t_s: float) -> list[ForceSample]:
        """Output sample ``k`` (element time ``t_elem``) as it reaches the host at ``t_s``: the
        frames the decoder makes of it (none when it is lost or damaged, more than one when
        it completes a frame held back)."""
        if not self._faults:
            return sim_fast.output_fast(self, k, t_elem, t_s)
        counter = self.counter
        f, status = self.measured_n(t_elem)
        self.counter = (self.counter + 1) % 65536
        self.frames_generated += 1
        samples: list[ForceSample] = []
        if not (self._happens(SimFault.STALE_STREAM) or self._happens(SimFault.DROPPED_FRAMES)):
            frame = encode_data_frame(counter, status, self.report.to_counts(f))
            if self._happens(SimFault.CORRUPT_BYTES):
                b = bytearray(frame)
                b[int(self._rng.integers(len(b)))] ^= 1 << int(self._rng.integers(8))
                frame = bytes(b)
            for out in self.decoder.feed(frame):
                if isinstance(out, DataFrame):
                    counts = out.forces_counts
                    fx, fy, fz = self.report.to_newtons(counts)
                    samples.append(ForceSample(t_s, out.counter, out.status, fx, fy, fz, counts))
        return samples
