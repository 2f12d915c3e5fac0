"""The profile sections that say how the rig moves and feels: ``[motion]``, ``[contact]``,
``[sensor]`` and ``[body]`` (frozen dataclasses, each checking its own values; the rest of the
profile, and loading it, is :mod:`hapex.config`, which re-exports these)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from hapex.errors import ConfigError


@dataclass(frozen=True)
class MotionConfig:
    probe_speed_mps: float = 0.10
    transit_speed_mps: float = 0.20  # the JACO2 Cartesian speed limit
    max_accel_mps2: float = 0.64  # the JACO2 Cartesian acceleration limit
    max_jerk_mps3: float = 10.0
    control_period_s: float = 0.02
    stream_period_s: float = 0.01
    position_gain_per_s: float = 5.0
    orientation_gain_per_s: float = 3.0
    max_tracking_error_m: float = 0.01
    singular_value_min: float = 0.02
    goal_tolerance_m: float = 0.0005
    # What the loop knows of the arm, as identified on it (defaults: an ideal arm). The age of a
    # joint reading on the loop's model time line, and each joint's velocity lag (time constant,
    # order 1 or 2: one pole or two equal ones): with either, the loop estimates the joints on
    # this actuator model (hapex.core.joint_estimate) and leads each joint's command by its lag.
    readback_age_s: float = 0.0
    actuator_lag_tau_s: tuple[float, ...] = (0.0,) * 6
    actuator_lag_order: tuple[int, ...] = (1,) * 6
    # Each joint's reached/commanded velocity ratio: the velocity observer starts from it and
    # refines it from the measured motion (hapex.core.compensation), if compensation is on.
    velocity_ratio: tuple[float, ...] = (1.0,) * 6
    velocity_compensation: bool = False
    # Each joint's backlash (full dead band), rad: the frozen-reading check allows for it.
    joint_backlash_rad: tuple[float, ...] = (0.0,) * 6
    # Whether the observer refines the ratios from the measured motion (False: kept as stated).
    velocity_ratio_learning: bool = True
    # Joint compliance, rad/Nm (zeros: stiff): the joints read are corrected by the deflection
    # under the tool's weight, which the encoders do not see (hapex.core.tool_load).
    joint_compliance_rad_per_nm: tuple[float, ...] = (0.0,) * 6
    # A transit or a retract slows to the probe's entry speed where its stick passes within
    # half a cell (less the stick's radius) of a cell not known free: a real obstacle's sliver
    # may reach that far into a cell held free (hapex.core.swept_clearance).
    slow_near_unknown: bool = True

    def __post_init__(self) -> None:
        c = self.joint_compliance_rad_per_nm
        if len(c) != 6 or not all(math.isfinite(v) and 0.0 <= v <= 0.01 for v in c):
            raise ConfigError("[motion] joint_compliance_rad_per_nm must be 6 values in 0..0.01")
        r = self.velocity_ratio
        if len(r) != 6 or not all(math.isfinite(v) and 0.5 <= v <= 1.5 for v in r):
            raise ConfigError("[motion] velocity_ratio must be 6 values in 0.5..1.5")
        v = self.readback_age_s
        if not (math.isfinite(v) and 0.0 <= v <= 0.1):
            raise ConfigError(f"[motion] readback_age_s must be 0..0.1 s, got {v}")
        t = self.actuator_lag_tau_s
        if len(t) != 6 or not all(math.isfinite(v) and 0.0 <= v <= 0.1 for v in t):
            raise ConfigError("[motion] actuator_lag_tau_s must be 6 values in 0..0.1 s")
        o = self.actuator_lag_order
        if len(o) != 6 or any(v not in (1, 2) for v in o):
            raise ConfigError("[motion] actuator_lag_order must be 6 values, each 1 or 2")
        b = self.joint_backlash_rad
        if len(b) != 6 or not all(math.isfinite(v) and 0.0 <= v <= 0.01 for v in b):
            raise ConfigError("[motion] joint_backlash_rad must be 6 values in 0..0.01 rad")

    @property
    def identified_lag(self) -> bool:
        """Whether the profile states an actuator lag or a read-back age for the loop."""
        return self.readback_age_s > 0.0 or any(t > 0.0 for t in self.actuator_lag_tau_s)


@dataclass(frozen=True)
class ContactConfig:
    lateral_threshold_n: float = 2.0
    axial_threshold_n: float = 4.0
    stale_after_s: float = 0.05
    # During a retract the contact thresholds are off (the stick may still press on what it
    # touched); a force whose magnitude exceeds this limit, or the magnitude the retract began
    # with plus the lateral threshold, is a snag and stops the retract.
    retract_limit_n: float = 8.0
    # The tip's travel allowed from the first sample over threshold to rest (the thesis's real
    # arm: at most 5 mm). Probes enter unknown cells no faster than the speed whose predicted
    # stop fits it (hapex.core.boundary), with ``stop_delay_s`` of travel at full speed
    # before the arm decelerates (the zero point waits up to one 10 ms firmware cycle).
    overtravel_budget_m: float = 0.005
    stop_delay_s: float = 0.012
    # A retract that begins with the sensor over its range (a touch at transit speed can press
    # past the OptoForce's capacity) may read "overload" until the tip has backed out by the
    # travel since the contact was detected plus this margin (the stick's and the dome's
    # compliance); an overload after that is a snag.
    retract_overload_margin_m: float = 0.005

    def __post_init__(self) -> None:
        for key in (
            "lateral_threshold_n",
            "axial_threshold_n",
            "stale_after_s",
            "retract_limit_n",
            "overtravel_budget_m",
            "retract_overload_margin_m",
        ):
            value = getattr(self, key)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"[contact] {key} must be a positive number, got {value}")
        if self.retract_limit_n < max(self.lateral_threshold_n, self.axial_threshold_n):
            raise ConfigError("[contact] retract_limit_n must not be below the thresholds")
        if not (math.isfinite(self.stop_delay_s) and self.stop_delay_s >= 0.0):
            raise ConfigError(f"[contact] stop_delay_s must be >= 0, got {self.stop_delay_s}")


@dataclass(frozen=True)
class SensorConfig:
    # The DAQ's rate and low-pass, chosen by `hapex bench daq` (BENCHMARKS.md): 1 kHz and the
    # 500 Hz filter detect a touch as soon as the unfiltered stream does, and the noise and
    # the stick's vibration stay under half of each threshold in free space.
    rate_hz: float = 1000.0
    filter_hz: float = 500.0
    # Simulated sensor only (drivers/optoforce/sim.py: the DAQ model). Noise: per axis at the
    # DAQ's internal 1 kHz, before its filter; latency: element sample to host.
    noise_n: float = 0.05
    vibration_n: float = 0.6
    contact_stiffness_n_per_m: float = 2000.0
    latency_s: float = 0.001


@dataclass(frozen=True)
class BodyConfig:
    """The mobile robot body as a box in the arm base frame."""

    min_m: tuple[float, float, float] = (-0.70, -0.30, -0.35)
    max_m: tuple[float, float, float] = (0.20, 0.30, -0.02)

    def __post_init__(self) -> None:
        if not all(lo < hi for lo, hi in zip(self.min_m, self.max_m)):
            raise ConfigError(f"[body] min_m {self.min_m} must be below max_m {self.max_m}")
