"""``hapex sensor stream``: configure an OptoForce DAQ and print its samples.

``--port`` takes a device path (``/dev/ttyACM0``), a simulator URL (``sim://optoforce``: an
in-process DAQ emulator on a pseudo-terminal, through the real serial driver) or a CAN port
(``can://socketcan/can0``). With ``--json`` each sample is one JSON object per line with
``t_s`` (seconds since the first sample), ``counter``, ``status``, ``fx``, ``fy``, ``fz``
(newtons, or raw counts with ``--raw``). The resolved set-up and a summary go to stderr.
"""

from __future__ import annotations

import asyncio
import json
import sys
from pathlib import Path

import typer

from drivers.optoforce.ports import sensor_for_port
from drivers.optoforce.protocol import Filter, Speed
from drivers.optoforce.scaling import SensitivityReport, SensitivityReportError, load_report
from drivers.optoforce.sensor import ForceSample
from drivers.optoforce.status import Status
from drivers.optoforce.stream import DaqStream, hex_spy
from hapex.config import CALIBRATION_DIR
from hapex.errors import ConfigError, UserError

DEFAULT_REPORT = CALIBRATION_DIR / "OMD-20-SE-40N.toml"

sensor_app = typer.Typer(help="OptoForce DAQ tools.", no_args_is_help=True)


def _log(text: str) -> None:
    print(f"hapex: {text}", file=sys.stderr, flush=True)


def parse_speed(rate_hz: float) -> Speed:
    try:
        return Speed.from_hz(rate_hz)
    except ValueError as e:
        raise UserError(f"--rate: {e}") from None


def parse_filter(filter_hz: float) -> Filter:
    try:
        return Filter.from_hz(filter_hz)
    except ValueError as e:
        raise UserError(f"--filter: {e}") from None


def load_sensitivity(path: Path | None) -> tuple[SensitivityReport, Path]:
    p = path or DEFAULT_REPORT
    try:
        return load_report(p), p
    except SensitivityReportError as e:
        raise ConfigError(str(e)) from None


def format_sample(s: ForceSample, t0_s: float, raw: bool, as_json: bool) -> str:
    if raw:
        counts = s.raw_counts or (0, 0, 0)
        fx: float | int = counts[0]
        fy: float | int = counts[1]
        fz: float | int = counts[2]
    else:
        fx, fy, fz = round(s.fx_n, 6), round(s.fy_n, 6), round(s.fz_n, 6)
    t = round(s.t_s - t0_s, 6)
    if as_json:
        return json.dumps(
            {"t_s": t, "counter": s.counter, "status": s.status, "fx": fx, "fy": fy, "fz": fz}
        )
    status = "" if s.status == 0 else f"  [{Status.decode(s.status).describe()}]"
    if raw:
        return f"{t:10.4f} {s.counter:7d} {s.status:#06x} {fx:9d} {fy:9d} {fz:9d}{status}"
    return f"{t:10.4f} {s.counter:7d} {s.status:#06x} {fx:+9.3f} {fy:+9.3f} {fz:+9.3f}{status}"


async def stream_samples(sensor: DaqStream, count: int | None, raw: bool, as_json: bool) -> int:
    await sensor.open()
    n = 0
    try:
        _log(
            f"sensor {sensor.port_name}: serial {sensor.serial_number}, "
            f"{sensor.speed.rate_hz:g} Hz, filter {sensor.filter.cutoff_hz or 'none'} Hz, "
            f"sensitivity {sensor.report.model}"
        )
        if not as_json:
            unit = "counts" if raw else "N"
            print(
                f"{'t_s':>10} {'counter':>7} {'status':>6} {'fx':>9} {'fy':>9} {'fz':>9}  ({unit})",
                flush=True,
            )
        t0: float | None = None
        async for s in sensor.samples():
            if t0 is None:
                t0 = s.t_s
            print(format_sample(s, t0, raw, as_json), flush=True)
            n += 1
            if count is not None and n >= count:
                break
    finally:
        st = sensor.stats
        await sensor.close()
        _log(
            f"{n} samples; {st.frames_accepted} frames accepted, {st.frames_rejected} rejected "
            f"by checksum, {st.bytes_rejected} bytes discarded, {st.gaps} counter gaps "
            f"({st.frames_missing} frames missing)"
        )
    return n


@sensor_app.command("stream")
def stream(
    port: str = typer.Option(..., "--port", help="device path, sim://optoforce, or can://IF/CH"),
    count: int | None = typer.Option(None, "--count", min=1, help="stop after N samples"),
    raw: bool = typer.Option(False, "--raw", help="print raw counts instead of newtons"),
    as_json: bool = typer.Option(False, "--json", help="one JSON object per line"),
    rate_hz: float = typer.Option(100.0, "--rate", help="DAQ rate: 1000, 333, 100, 30 or 10 Hz"),
    filter_hz: float = typer.Option(15.0, "--filter", help="DAQ low-pass: 0 (none) .. 500 Hz"),
    sensitivity: Path | None = typer.Option(None, "--sensitivity", help="sensitivity report"),
    spy: bool = typer.Option(False, "--spy", help="hex log of every byte to stderr"),
) -> None:
    """Configure the DAQ and print samples (Ctrl-C to stop)."""
    speed = parse_speed(rate_hz)
    filt = parse_filter(filter_hz)
    report, _ = load_sensitivity(sensitivity)
    sensor = sensor_for_port(
        port,
        speed=speed,
        filter=filt,
        report=report,
        spy=hex_spy(sys.stderr.write) if spy else None,
    )
    asyncio.run(stream_samples(sensor, count, raw, as_json))


def register(app: typer.Typer) -> None:
    app.add_typer(sensor_app, name="sensor")
