"""Profiles: the TOML files in ``profiles/`` that say how the rig is built and driven.

A profile is named (``sim``, ``thesis``, ``jaco2-usb``) or given as a path. Every section maps to
a frozen dataclass; unknown keys are refused so a typo never silently falls back to a default.
"""

from __future__ import annotations

import math
import sys
import tomllib
from dataclasses import dataclass, field, fields
from enum import Enum
from pathlib import Path
from typing import Any, TypeVar

from hapex.config_sections import BodyConfig, ContactConfig, MotionConfig, SensorConfig
from hapex.core.grid import GridSpec
from hapex.errors import ConfigError, UserError


def shipped_root(package_dir: Path | None = None, prefix: str | None = None) -> Path:
    """Where ``profiles/`` and ``calibration/`` are: beside the package in a source checkout
    (``make venv`` installs it editable), else ``<prefix>/share/hapex``, where a wheel installs
    them (pyproject.toml's data-files)."""
    source = (package_dir or Path(__file__).resolve().parent).parent
    if (source / "profiles").is_dir():
        return source
    return Path(prefix if prefix is not None else sys.prefix) / "share" / "hapex"


PROJECT_ROOT = shipped_root()
PROFILES_DIR = PROJECT_ROOT / "profiles"
WORLDS_DIR = PROFILES_DIR / "worlds"
CALIBRATION_DIR = PROJECT_ROOT / "calibration"
DEFAULT_PROFILE = "sim"


class ArmDriver(str, Enum):
    MOCK = "mock"
    KINOVA_USB = "kinova-usb"
    KINOVA_CAN = "kinova-can"


class SensorDriver(str, Enum):
    SIM = "sim"
    OPTOFORCE_SERIAL = "optoforce-serial"
    OPTOFORCE_CAN = "optoforce-can"


@dataclass(frozen=True)
class DriversConfig:
    arm: ArmDriver = ArmDriver.MOCK
    sensor: SensorDriver = SensorDriver.SIM
    sensor_port: str = ""
    can_channel: str = "can0"
    can_interface: str = "socketcan"
    arm_serial: str = ""
    calibration: str = ""
    # The force sensor's sensitivity report (counts per newton per axis, drivers.optoforce.scaling):
    # a file as the calibration is named (a path, else a name in the user's calibration folder,
    # then the shipped calibration/). Empty: the OMD-20-SE-40N's nominal figures (the thesis's
    # sensor). Every unit ships with its own report; a sensor of another model needs its own.
    sensitivity_report: str = ""
    # The mock arm's actuator dynamics (drivers.kinova.dynamics): "ideal" (a plain integrator
    # behind the firmware's queue and truncation) or "calibrated" (lag, velocity shortfall,
    # read-back age, backlash and sag, calibrated to the thesis's real-arm figures).
    mock_dynamics: str = "ideal"

    def __post_init__(self) -> None:
        from drivers.kinova.dynamics import DYNAMICS

        if self.mock_dynamics not in DYNAMICS:
            known = ", ".join(sorted(DYNAMICS))
            raise ConfigError(
                f"[drivers] mock_dynamics must be one of {known}, got {self.mock_dynamics!r}"
            )

    @property
    def is_simulated(self) -> bool:
        return self.arm is ArmDriver.MOCK and self.sensor is SensorDriver.SIM


@dataclass(frozen=True)
class ArmConfig:
    """The arm model and its reference configurations (Kinova API angles, degrees)."""

    urdf: str = "j2n6s300.urdf"
    # The factory home position of the JACO2.
    home_deg: tuple[float, ...] = (275.3, 167.6, 57.4, 240.8, 82.8, 75.8)
    # The ready configuration: the stick tip at the middle of the grid at the exploring
    # orientation (default: the default grid and tool, as profiles/sim.toml). It picks the IK
    # branch the per-cell IK table is seeded from, so every cell's solution is a continuous
    # deformation of this pose.
    ready_deg: tuple[float, ...] = (223.7, 219.5, 87.6, 247.8, 80.4, 196.6)
    # Margin added around each link's and the tool's enclosing capsule (collision model), metres.
    link_margin_m: float = 0.02

    def __post_init__(self) -> None:
        for key in ("home_deg", "ready_deg"):
            values = getattr(self, key)
            if len(values) != 6 or not all(math.isfinite(v) for v in values):
                raise ConfigError(f"[arm] {key} must be 6 finite joint angles in degrees")
        if not (math.isfinite(self.link_margin_m) and 0.0 <= self.link_margin_m <= 0.2):
            raise ConfigError(f"[arm] link_margin_m must be 0..0.2 m, got {self.link_margin_m}")


@dataclass(frozen=True)
class ToolConfig:
    """The sensing tool held in the gripper: handle, sensor, stick.

    Everything lies along the end-effector z axis (out of the hand). The handle spans
    ``sensor_offset_m - handle_length_m .. sensor_offset_m`` from the end-effector origin; the
    sensor (a cylinder ``sensor_length_m`` long) is centred at ``sensor_offset_m``; the stick runs
    from the sensor to the tip, ``stick_length_m`` further out.

    The fixed exploring orientation of the stick (see ``ArmModel.exploring_rotation``):
    ``R_base_tip = Rz(yaw) * Ry(90 deg + pitch) * Rz(roll)``: with all three zero the stick (tip
    z) points forward along base +x and the tip x axis points down (base -z); ``pitch_deg`` > 0
    tips the stick down, ``yaw_deg`` > 0 turns it left, ``roll_deg`` turns the tool about the
    stick. A tilt keeps exploring moves off the stick's axis so the stick can bend before it
    bottoms out (thesis, section 6.3).
    """

    handle_length_m: float = 0.10
    handle_radius_m: float = 0.03
    sensor_offset_m: float = 0.06
    sensor_length_m: float = 0.03
    sensor_radius_m: float = 0.025
    stick_length_m: float = 0.30
    stick_radius_m: float = 0.006
    stick_mass_kg: float = 0.05
    # Default orientation (as profiles/sim.toml): 15 degrees down, 30 degrees left, which keeps
    # the straight-wrist singularity out of the default grid.
    pitch_deg: float = 15.0
    yaw_deg: float = 30.0
    roll_deg: float = 0.0
    # Further candidate stick directions (hapex.core.directions): the stick trails behind its
    # tip, so obstacles and unreachable cells shadow the cells behind them; from another
    # direction the shadows fall elsewhere. Each entry is (pitch_deg, yaw_deg, roll_deg), as
    # the fields above (roll only the preferred roll: the stick task leaves it free). Default
    # (as profiles/sim.toml): from the front tilted down both ways, level both ways, from
    # above tilted both ways, steeper both ways, from both sides, straight forward, straight
    # down, level 20 left, from below 15 up both ways.
    extra_orientations_deg: tuple[tuple[float, float, float], ...] = (
        (30.0, 30.0, 0.0),
        (30.0, -30.0, 0.0),
        (15.0, -30.0, 0.0),
        (0.0, 45.0, 0.0),
        (0.0, -45.0, 0.0),
        (45.0, 30.0, 0.0),
        (45.0, -30.0, 0.0),
        (50.0, 30.0, 0.0),
        (50.0, -30.0, 0.0),
        (35.0, 60.0, 0.0),
        (35.0, -60.0, 0.0),
        (0.0, 0.0, 0.0),
        (90.0, 0.0, 0.0),
        (0.0, 20.0, 0.0),
        (-15.0, 30.0, 0.0),
        (-15.0, -30.0, 0.0),
    )
    # The probe rule (thesis, section 6.3): a lateral probe moves at least this far off the
    # stick axis; an axial probe (along the stick, 4 N threshold) at most this far.
    probe_lateral_min_deg: float = 40.0
    probe_axial_max_deg: float = 10.0
    # A tactile request descends only at directions whose stick points at least this far down
    # (0: level or down; a stick pointing up has its root lower than its tip). A descent's
    # contact is the terrain's once a second direction agrees (hapex.core.tip_evidence; a level
    # stick's side on a box top was read as the tip's, BENCHMARKS.md 6b).
    descent_min_pitch_deg: float = 0.0

    def at_orientation(self, pitch_deg: float, yaw_deg: float, roll_deg: float) -> ToolConfig:
        """This tool held at another exploring orientation (no further passes of its own)."""
        from dataclasses import replace

        return replace(
            self, pitch_deg=pitch_deg, yaw_deg=yaw_deg, roll_deg=roll_deg, extra_orientations_deg=()
        )

    def __post_init__(self) -> None:
        for key in (
            "handle_length_m",
            "handle_radius_m",
            "sensor_length_m",
            "sensor_radius_m",
            "stick_length_m",
            "stick_radius_m",
        ):
            value = getattr(self, key)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"[tool] {key} must be a positive length, got {value}")
        if self.stick_length_m > 1.0:
            raise ConfigError(f"[tool] stick_length_m {self.stick_length_m} m is over 1 m")
        if not math.isfinite(self.sensor_offset_m):
            raise ConfigError("[tool] sensor_offset_m must be a finite length")
        for key in ("pitch_deg", "yaw_deg", "roll_deg"):
            if not math.isfinite(getattr(self, key)):
                raise ConfigError(f"[tool] {key} must be a finite angle in degrees")
        dp = self.descent_min_pitch_deg
        if not (math.isfinite(dp) and 0.0 <= dp <= 90.0):
            raise ConfigError(f"[tool] descent_min_pitch_deg must be 0..90, got {dp}")
        lat, ax = self.probe_lateral_min_deg, self.probe_axial_max_deg
        if not (math.isfinite(lat) and 0.0 <= lat <= 90.0):
            raise ConfigError(f"[tool] probe_lateral_min_deg must be 0..90, got {lat}")
        if not (math.isfinite(ax) and 0.0 <= ax <= lat):
            raise ConfigError(
                f"[tool] probe_axial_max_deg must be 0..probe_lateral_min_deg, got {ax}"
            )


@dataclass(frozen=True)
class GridConfig:
    """Where the grid sits in the arm base frame (see hapex.core.grid for the index convention).

    Defaults: the default placement of profiles/sim.toml (6 cm cells, near face 0.60 m ahead,
    bottom 0.10 m below the base), which the arm reaches at the default tool orientation; the
    thesis's placement (10 cm cells, 0.5 m ahead, 0.1 m up) is profiles/thesis.toml.
    """

    cell_size_m: float = 0.06
    first_layer_x_m: float = 0.60
    bottom_z_m: float = -0.10
    center_y_m: float = 0.0
    shape: tuple[int, int, int] = (10, 10, 6)
    # Whether the space over the grid's top face (and over its near edge) is known free, so
    # that a top-row cell may be probed downwards from the point above it. Off by default:
    # only the front is known free (the thesis: the robot came from there); something may
    # stand above a grid smaller than its world.
    above_known_free: bool = False
    # Whether a cell no ordinary probe reaches may be probed with the stick (only) let through
    # cells not known yet, once nothing else is left (hapex.core.probe_through; a contact on
    # such a probe is placed nowhere).
    through_probes: bool = True
    # Whether, before the last word, every probe still possible on the final map (every
    # direction, every launch) is made, round after round until one changes nothing
    # (hapex.runtime.final_check). Off only to measure what it adds.
    final_check: bool = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.cell_size_m) and self.cell_size_m > 0.0):
            raise ConfigError(f"[grid] cell_size_m must be positive, got {self.cell_size_m}")
        if not all(
            math.isfinite(v) for v in (self.first_layer_x_m, self.bottom_z_m, self.center_y_m)
        ):
            raise ConfigError("[grid] placement must be finite numbers of metres")
        if min(self.shape) < 1:
            raise ConfigError(f"[grid] shape must be at least 1 cell per axis, got {self.shape}")

    def spec(self, shape: tuple[int, int, int] | None = None) -> GridSpec:
        return GridSpec.placed(
            shape or self.shape,
            self.cell_size_m,
            self.first_layer_x_m,
            self.bottom_z_m,
            self.center_y_m,
        )


@dataclass(frozen=True)
class Profile:
    name: str
    description: str = ""
    world: str = "benchmark"
    drivers: DriversConfig = field(default_factory=DriversConfig)
    arm: ArmConfig = field(default_factory=ArmConfig)
    tool: ToolConfig = field(default_factory=ToolConfig)
    grid: GridConfig = field(default_factory=GridConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    contact: ContactConfig = field(default_factory=ContactConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    body: BodyConfig = field(default_factory=BodyConfig)
    source: str = ""

    @property
    def urdf_path(self) -> Path:
        p = Path(self.arm.urdf)
        return p if p.is_absolute() else PROFILES_DIR / p

    @property
    def home_rad(self) -> tuple[float, ...]:
        return tuple(math.radians(v) for v in self.arm.home_deg)

    @property
    def ready_rad(self) -> tuple[float, ...]:
        return tuple(math.radians(v) for v in self.arm.ready_deg)

    def to_dict(self) -> dict[str, Any]:
        """The resolved profile as plain data (for run folders and logs)."""
        out: dict[str, Any] = {"name": self.name, "description": self.description}
        out["world"] = self.world
        out["source"] = self.source
        for f in fields(self):
            v = getattr(self, f.name)
            if hasattr(v, "__dataclass_fields__"):
                out[f.name] = {
                    g.name: (x.value if isinstance(x, Enum) else x)
                    for g in fields(v)
                    for x in [getattr(v, g.name)]
                }
        return out


T = TypeVar("T")


def _build(cls: type[T], data: dict[str, Any], where: str) -> T:
    known = {f.name: f for f in fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(unknown)}")
    kwargs: dict[str, Any] = {}
    defaults = cls()  # type: ignore[call-arg]
    for key, value in data.items():
        default = getattr(defaults, key)
        try:
            if isinstance(default, Enum):
                value = type(default)(value)
            elif isinstance(default, tuple) and key.endswith("orientations_deg"):
                # A list of [pitch, yaw, roll] triples, any number of them.
                value = tuple(tuple(float(x) for x in v) for v in value)
                if any(len(v) != 3 for v in value):
                    raise ValueError("expected a list of [pitch_deg, yaw_deg, roll_deg]")
            elif isinstance(default, tuple):
                value = tuple(value)
                if len(value) != len(default):
                    raise ValueError(f"expected {len(default)} values")
                value = tuple(type(d)(v) for d, v in zip(default, value))
            elif isinstance(default, bool):
                value = bool(value)
            elif isinstance(default, float):
                value = float(value)
            elif isinstance(default, int):
                value = int(value)
            elif isinstance(default, str):
                value = str(value)
        except (TypeError, ValueError) as e:
            raise ConfigError(f"{where}: bad value for {key}: {e}") from None
        kwargs[key] = value
    try:
        return cls(**kwargs)
    except ConfigError as e:  # a section's own check: say which file it is in
        file = where.rsplit(" [", 1)[0]
        raise ConfigError(f"{file}: {e}") from None


_SECTIONS = {
    "drivers": DriversConfig,
    "arm": ArmConfig,
    "tool": ToolConfig,
    "grid": GridConfig,
    "motion": MotionConfig,
    "contact": ContactConfig,
    "sensor": SensorConfig,
    "body": BodyConfig,
}


def available_profiles() -> list[str]:
    return sorted(p.stem for p in PROFILES_DIR.glob("*.toml"))


def resolve_profile_path(name_or_path: str) -> Path:
    p = Path(name_or_path)
    if p.suffix == ".toml" or "/" in name_or_path:
        if not p.is_file():
            raise ConfigError(f"profile file not found: {name_or_path}")
        return p
    candidate = PROFILES_DIR / f"{name_or_path}.toml"
    if not candidate.is_file():
        names = ", ".join(available_profiles()) or "none"
        raise UserError(f"unknown profile {name_or_path!r} (available: {names})")
    return candidate


def load_profile(name_or_path: str = DEFAULT_PROFILE) -> Profile:
    """Load a profile by name (``profiles/NAME.toml``) or by path."""
    path = resolve_profile_path(name_or_path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"cannot read profile {path}: {e}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"profile {path} is not valid TOML: {e}") from None
    where = f"profile {path.name}"
    kwargs: dict[str, Any] = {"name": str(data.pop("name", path.stem)), "source": str(path)}
    for key in ("description", "world"):
        if key in data:
            kwargs[key] = str(data.pop(key))
    for section, cls in _SECTIONS.items():
        if section in data:
            raw = data.pop(section)
            if not isinstance(raw, dict):
                raise ConfigError(f"{where}: [{section}] must be a table")
            kwargs[section] = _build(cls, raw, f"{where} [{section}]")
    if data:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(sorted(data))}")
    profile = Profile(**kwargs)
    from hapex.profile_limits import check_profile  # every value against the rig's limits

    check_profile(profile)
    return profile
