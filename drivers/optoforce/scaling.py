"""Counts to newtons from a sensor's own sensitivity report.

A sensitivity report lists, per force axis, the nominal capacity (N), the counts the sensor
gives at that capacity, and counts per newton. ``F_n = counts / counts_per_n``, per axis: public
drivers have double-scaled or applied the Fz factor to every axis, so raw counts and the
sensitivity stay separate here (a :class:`~drivers.optoforce.sensor.ForceSample` always keeps
its raw counts).

Report file (TOML, one per sensor model or unit, in ``calibration/``)::

    model = "OMD-20-SE-40N"
    serial = ""                    # empty: nominal values for the model
    source = "..."                 # where the numbers come from

    [fx]
    capacity_n = 20.0
    counts_at_capacity = 10000
    counts_per_n = 500.0           # optional; must agree with the two above within 2 %
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from drivers.errors import DriverError

AXES = ("fx", "fy", "fz")
_AGREEMENT = 0.02


class SensitivityReportError(DriverError):
    """A sensitivity report file is missing, unreadable or inconsistent."""


@dataclass(frozen=True, slots=True)
class AxisSensitivity:
    capacity_n: float
    counts_at_capacity: int
    counts_per_n: float

    def __post_init__(self) -> None:
        if not (self.capacity_n > 0 and self.counts_at_capacity > 0 and self.counts_per_n > 0):
            raise ValueError("capacity, counts at capacity and counts per N must be positive")
        implied = self.counts_at_capacity / self.capacity_n
        if abs(implied - self.counts_per_n) > _AGREEMENT * implied:
            raise ValueError(
                f"counts_per_n {self.counts_per_n:g} disagrees with counts_at_capacity / "
                f"capacity_n = {implied:g}"
            )

    @classmethod
    def from_capacity(cls, capacity_n: float, counts_at_capacity: int) -> AxisSensitivity:
        return cls(capacity_n, counts_at_capacity, counts_at_capacity / capacity_n)


@dataclass(frozen=True, slots=True)
class SensitivityReport:
    model: str
    fx: AxisSensitivity
    fy: AxisSensitivity
    fz: AxisSensitivity
    serial: str = ""
    source: str = ""

    def to_newtons(self, counts: tuple[int, int, int]) -> tuple[float, float, float]:
        """(Fx, Fy, Fz) in newtons, sensor frame, from raw counts."""
        return (
            counts[0] / self.fx.counts_per_n,
            counts[1] / self.fy.counts_per_n,
            counts[2] / self.fz.counts_per_n,
        )

    def to_counts(self, forces_n: tuple[float, float, float]) -> tuple[int, int, int]:
        """The nearest integer counts for forces in newtons (the simulated sensor's ADC)."""
        return (
            round(forces_n[0] * self.fx.counts_per_n),
            round(forces_n[1] * self.fy.counts_per_n),
            round(forces_n[2] * self.fz.counts_per_n),
        )

    def over_capacity(self, forces_n: tuple[float, float, float]) -> tuple[bool, bool, bool]:
        return (
            abs(forces_n[0]) > self.fx.capacity_n,
            abs(forces_n[1]) > self.fy.capacity_n,
            abs(forces_n[2]) > self.fz.capacity_n,
        )


# Nominal values for the thesis's sensor (hardware.md). Shipped also as
# calibration/OMD-20-SE-40N.toml; a unit's own report should replace it.
OMD_20_SE_40N_NOMINAL = SensitivityReport(
    model="OMD-20-SE-40N",
    fx=AxisSensitivity.from_capacity(20.0, 10000),
    fy=AxisSensitivity.from_capacity(20.0, 10000),
    fz=AxisSensitivity.from_capacity(40.0, 16000),
    source="nominal values of the model (hardware.md)",
)


def parse_report(text: str, where: str = "sensitivity report") -> SensitivityReport:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SensitivityReportError(f"{where} is not valid TOML: {e}") from None
    try:
        axes = {}
        for axis in AXES:
            table = data.get(axis)
            if not isinstance(table, dict):
                raise ValueError(f"missing [{axis}] table")
            unknown = set(table) - {"capacity_n", "counts_at_capacity", "counts_per_n"}
            if unknown:
                raise ValueError(f"[{axis}]: unknown key(s) {', '.join(sorted(unknown))}")
            cap = float(table["capacity_n"])
            counts = int(table["counts_at_capacity"])
            per_n = float(table.get("counts_per_n", counts / cap if cap else math.nan))
            axes[axis] = AxisSensitivity(cap, counts, per_n)
        return SensitivityReport(
            model=str(data.get("model", "")),
            serial=str(data.get("serial", "")),
            source=str(data.get("source", "")),
            **axes,
        )
    except (KeyError, TypeError, ValueError, ZeroDivisionError) as e:
        raise SensitivityReportError(f"{where}: {e}") from None


def load_report(path: str | Path) -> SensitivityReport:
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise SensitivityReportError(f"sensitivity report not found: {p}") from None
    except (OSError, UnicodeDecodeError) as e:
        raise SensitivityReportError(f"cannot read sensitivity report {p}: {e}") from None
    return parse_report(text, str(p))
