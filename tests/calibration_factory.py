"""A valid force-sensor calibration for tests, with any field changed by keyword."""

from __future__ import annotations

from typing import Any

from hapex.core.calibration import Calibration

DEFAULTS: dict[str, Any] = dict(
    sensor_serial="ISE0A129",
    offset_sensor_n=(0.1, 0.2, 2.0),
    weight_base_n=(0.0, 0.0, -0.49),
    noise_std_n=(0.05, 0.05, 0.05),
    noise_peak_n=(0.2, 0.2, 0.2),
    residual_rms_n=0.01,
    lateral_threshold_n=2.0,
    axial_threshold_n=4.0,
    lateral_margin_ratio=5.0,
    axial_margin_ratio=10.0,
    orientations=6,
)


def calibration(**changes: Any) -> Calibration:
    """The defaults above with ``changes`` applied (no validation skipped)."""
    return Calibration(**{**DEFAULTS, **changes})
