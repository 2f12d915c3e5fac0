"""The simulated DAQ's hot path (drivers/optoforce/sim.py): the same samples, bit for bit,
with less work per sample.

Without faults, output sample ``k`` is computed from a block drawn ahead: the vibration at its
element times (the same expression, evaluated by numpy over the block) and the noise (the same
generator, drawn for the block at once: the same numbers in the same order). A fault can
consume the generator between samples, so before any fault path (and any direct call of
``element_n`` / ``measured_n``) the generator is put back exactly where the per-sample draws
would have left it (:func:`sync_rng`).

:func:`push_stream` delivers the stream as plain callbacks on a clock that schedules them
(``clock.call_at``), with no task switch per sample.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from drivers.optoforce import sim as _sim  # its constants, read at call time (it imports us)
from drivers.optoforce.protocol import DataFrame, encode_data_frame
from drivers.optoforce.sensor import ForceSample
from drivers.optoforce.status import Fault, encode_status

if TYPE_CHECKING:
    from drivers.optoforce.sim import SimulatedSensor, Vec3

# Output samples per block of the hot path (0.1 s at 1 kHz).
_BLOCK_SAMPLES = 100

# ForceSample's slots, set directly (the frozen dataclass's __init__ goes through
# object.__setattr__ per field): the same object, equal field for field.
_new = object.__new__
_SLOTS = tuple(
    getattr(ForceSample, f).__set__
    for f in ("t_s", "counter", "status", "fx_n", "fy_n", "fz_n", "raw_counts")
)


def new_sample(
    t_s: float,
    counter: int,
    status: int,
    fx_n: float,
    fy_n: float,
    fz_n: float,
    raw_counts: tuple[int, int, int] | None,
) -> ForceSample:
    """``ForceSample(t_s, counter, status, fx_n, fy_n, fz_n, raw_counts)``, built faster."""
    s = _new(ForceSample)
    a, b, c, d, e, f, g = _SLOTS
    a(s, t_s)
    b(s, counter)
    c(s, status)
    d(s, fx_n)
    e(s, fy_n)
    f(s, fz_n)
    g(s, raw_counts)
    return s


@dataclass
class Block:
    """The vibration at the element times of output samples ``k0 .. k0 + n - 1``, the noise
    of the next ``n * divisor`` element samples (``used`` of them taken so far), and the
    generator's state before the noise was drawn."""

    k0: int
    n: int
    t_out: list[float]
    vib_x: list[float]
    vib_y: list[float]
    noise: list[list[float]]
    rng_state: Mapping[str, Any]
    used: int = 0


def new_block(sensor: SimulatedSensor, k: int) -> Block:
    """The block of output samples from ``k``, drawn from the sensor's generator now."""
    n = _BLOCK_SAMPLES
    d = sensor.divisor
    dt = 1.0 / _sim.INTERNAL_RATE_HZ
    ks = np.arange(k, k + n, dtype=np.int64)
    # Element times, oldest first within each output sample: t_s - i * dt, i = d-1 .. 0.
    t_out = sensor._t0_s + ks * sensor.period_s
    times = t_out[:, None] - np.arange(d - 1, -1, -1)[None, :] * dt
    amp = sensor.vibration_n / math.sqrt(2.0)
    vib = []
    for axis in range(2):
        v = np.zeros_like(times)
        for f, w, ph in zip(
            _sim._VIBRATION_FREQS_HZ, _sim._VIBRATION_WEIGHTS, sensor._phases[axis]
        ):
            v = v + w * np.sin(2.0 * math.pi * f * times + ph)
        vib.append((amp * v).ravel().tolist())
    state = sensor._rng.bit_generator.state
    if sensor.noise_n > 0:
        noise = sensor._rng.normal(0.0, sensor.noise_n, (n * d, 3)).tolist()
    else:
        noise = [[0.0, 0.0, 0.0]] * (n * d)
    return Block(k, n, t_out.tolist(), vib[0], vib[1], noise, state)


def sync_rng(sensor: SimulatedSensor) -> None:
    """Leave the generator where per-sample draws up to now would have left it."""
    b = sensor._block
    if b is None:
        return
    sensor._block = None
    if sensor.noise_n > 0 and b.used < len(b.noise):
        sensor._rng.bit_generator.state = b.rng_state
        if b.used:
            sensor._rng.normal(0.0, sensor.noise_n, (b.used, 3))


def measured_fast(sensor: SimulatedSensor, k: int, t_elem: float) -> tuple[Vec3, int]:
    """``measured_n(t_elem)`` of output sample ``k`` without faults, from the block."""
    b = sensor._block
    d = sensor.divisor
    if b is None or not b.k0 <= k < b.k0 + b.n or b.used + d > len(b.noise):
        sync_rng(sensor)
        b = sensor._block = new_block(sensor, k)
    j = k - b.k0
    if b.t_out[j] != t_elem:  # re-opened while the sample was due: not the block's time
        return sensor.measured_n(t_elem)
    a = sensor._alpha
    y = sensor._y
    t_s = b.t_out[j]
    off = sensor._false_offset_n
    source = sensor.force_source
    if d == 1 and y is not None:  # one element sample per output sample (the 1 kHz rate)
        true = source(t_s)
        nz = b.noise[b.used]
        b.used += 1
        y0, y1, y2 = y
        y0 += a * (true[0] + b.vib_x[j] + nz[0] + off[0] - y0)
        y1 += a * (true[1] + b.vib_y[j] + nz[1] + off[1] - y1)
        y2 += a * (true[2] + 0.0 + nz[2] + off[2] - y2)
        y[0] = y0
        y[1] = y1
        y[2] = y2
        r = sensor.report
        if abs(y0) > r.fx.capacity_n or abs(y1) > r.fy.capacity_n or abs(y2) > r.fz.capacity_n:
            return _overloaded((y0, y1, y2), r)
        return (y0, y1, y2), sensor._status_clear
    dt = 1.0 / _sim.INTERNAL_RATE_HZ
    for i in range(d - 1, -1, -1):
        e = j * d + (d - 1 - i)
        true = source(t_s - i * dt)
        nz = b.noise[b.used]
        b.used += 1
        x0 = true[0] + b.vib_x[e] + nz[0] + off[0]
        x1 = true[1] + b.vib_y[e] + nz[1] + off[1]
        x2 = true[2] + 0.0 + nz[2] + off[2]
        if y is None:
            y = [x0, x1, x2]
        else:
            y[0] += a * (x0 - y[0])
            y[1] += a * (x1 - y[1])
            y[2] += a * (x2 - y[2])
    assert y is not None
    sensor._y = y
    f = (y[0], y[1], y[2])
    r = sensor.report
    if abs(f[0]) > r.fx.capacity_n or abs(f[1]) > r.fy.capacity_n or abs(f[2]) > r.fz.capacity_n:
        return _overloaded(f, r)
    return f, sensor._status_clear


def _overloaded(f: Vec3, r: Any) -> tuple[Vec3, int]:
    faults = Fault.NONE
    for bit, o in zip(_sim._OVERLOAD_BITS, r.over_capacity(f)):
        if o:
            faults |= bit
    return f, encode_status(faults)


def output_fast(sensor: SimulatedSensor, k: int, t_elem: float, t_s: float) -> list[ForceSample]:
    """``sensor._output(k, t_elem, t_s)`` without faults: the frames the decoder makes of
    output sample ``k``, through the bytes only when the decoder holds some back."""
    counter = sensor.counter
    f, status = measured_fast(sensor, k, t_elem)
    sensor.counter = (counter + 1) % 65536
    sensor.frames_generated += 1
    r = sensor.report
    cx, cy, cz = r.fx.counts_per_n, r.fy.counts_per_n, r.fz.counts_per_n
    counts = (round(f[0] * cx), round(f[1] * cy), round(f[2] * cz))  # report.to_counts
    # The frame's bytes through the decoder, or (nothing held back in it) the same counts and
    # statistics without the bytes.
    got = sensor.decoder.feed_data(counter, status, counts)
    if got is not None:
        return [new_sample(t_s, counter, status, got[0] / cx, got[1] / cy, got[2] / cz, got)]
    frame = encode_data_frame(counter, status, counts)
    return [
        ForceSample(t_s, out.counter, out.status, *r.to_newtons(c), c)
        for out in sensor.decoder.feed(frame)
        if isinstance(out, DataFrame)
        for c in (out.forces_counts,)
    ]


def push_stream(
    sensor,
    on_sample: Callable[[ForceSample], None],
    on_end: Callable[[BaseException | None], None],
) -> Callable[[], None] | None:
    """The stream of :meth:`samples` as callbacks, on a clock that schedules plain
    callbacks (``clock.call_at(t_s, fn)``, where a task sleeping until ``t_s`` would
    resume); None on any other clock (use :meth:`samples`).

    ``on_sample`` gets every sample at the moment :meth:`samples` would yield it, in the
    same order; ``on_end`` is called once when the stream ends: None when the sensor was
    closed, the StaleStream (or any other exception, ``on_sample``'s own included) that
    would have ended :meth:`samples`. Returns a function that ends the stream silently.
    Starts like a task created now (``loop.call_soon``)."""
    call_at = getattr(sensor.clock, "call_at", None)
    if call_at is None:
        return None
    live = [True]
    st = [0, 0.0, 0.0]  # next sample k, its element time, when the host last got one

    def end(e: BaseException | None) -> None:
        live[0] = False
        on_end(e)

    def wait() -> None:
        if not sensor._open:
            end(None)
            return
        k = int(st[0])
        st[1] = sensor._t0_s + k * sensor.period_s
        call_at(st[1] + sensor.latency_s, wake)

    def start() -> None:
        if not live[0]:
            return
        now = sensor.clock.now_s()
        st[0] = max(1, math.ceil((now - sensor._t0_s) / sensor.period_s - 1e-9))
        st[2] = now
        wait()

    # A clock that lets a directly called callback run its own next instant at once (the
    # simulated clock's run_next_now): the next sample then follows without the heap, where
    # the clock would have run it anyway.
    run_next_now = getattr(sensor.clock, "run_next_now", None)

    def wake() -> None:
        while live[0]:
            k = int(st[0])
            st[0] = k + 1
            if not sensor._open:
                end(None)
                return
            t_s = sensor.clock.now_s()
            try:
                out = sensor._output(k, st[1], t_s)
                for sample in out:
                    st[2] = t_s
                    on_sample(sample)
            except Exception as e:  # noqa: BLE001 - it ends the stream, as in samples()
                end(e)
                return
            if not out and t_s - st[2] >= sensor.stale_after_s - 1e-9:
                end(sensor._stale())
                return
            if run_next_now is None or not live[0] or not sensor._open:
                wait()
                return
            # wait(), unless the clock lets this call run the next sample itself
            st[1] = sensor._t0_s + int(st[0]) * sensor.period_s
            t_next = st[1] + sensor.latency_s
            if not run_next_now(t_next):
                call_at(t_next, wake)
                return

    def cancel() -> None:
        live[0] = False

    asyncio.get_running_loop().call_soon(start)
    return cancel
