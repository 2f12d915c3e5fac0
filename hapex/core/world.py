"""Obstacle worlds for the simulated rig: axis-aligned boxes in the arm base frame.

World file (TOML), base frame (x forward, y left, z up), metres::

    name = "benchmark"
    [[box]]
    name = "floor-object"        # optional
    min_m = [0.6, -0.2, -0.4]
    max_m = [0.9,  0.1,  0.4]
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

from hapex.errors import ConfigError, UserError

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Box:
    min_m: Vec3
    max_m: Vec3
    name: str = ""

    def overlap_volume_m3(self, lo: Vec3, hi: Vec3) -> float:
        v = 1.0
        for a0, a1, b0, b1 in zip(self.min_m, self.max_m, lo, hi):
            d = min(a1, b1) - max(a0, b0)
            if d <= 0.0:
                return 0.0
            v *= d
        return v

    def contains(self, p: Vec3) -> bool:
        return all(lo <= x <= hi for lo, x, hi in zip(self.min_m, p, self.max_m))

    @property
    def center_m(self) -> Vec3:
        return tuple((a + b) / 2.0 for a, b in zip(self.min_m, self.max_m))  # type: ignore[return-value]

    @property
    def size_m(self) -> Vec3:
        return tuple(b - a for a, b in zip(self.min_m, self.max_m))  # type: ignore[return-value]


@dataclass(frozen=True)
class World:
    name: str
    boxes: tuple[Box, ...]
    source: str = ""

    def occupies(self, lo: Vec3, hi: Vec3, min_fraction: float = 1e-6) -> bool:
        """Whether any box fills more than ``min_fraction`` of the region ``[lo, hi]``."""
        vol = 1.0
        for a, b in zip(lo, hi):
            vol *= b - a
        return any(box.overlap_volume_m3(lo, hi) > min_fraction * vol for box in self.boxes)


def _vec3(value: object, where: str) -> Vec3:
    if not isinstance(value, list) or len(value) != 3:
        raise ConfigError(f"{where}: expected [x, y, z]")
    try:
        return (float(value[0]), float(value[1]), float(value[2]))
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: expected three numbers") from None


def parse_world(text: str, source: str = "<string>") -> World:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"world {source} is not valid TOML: {e}") from None
    boxes = []
    raw_boxes = data.get("box", [])
    if not isinstance(raw_boxes, list):
        raise ConfigError(f"world {source}: [[box]] must be an array of tables")
    for i, raw in enumerate(raw_boxes):
        where = f"world {source} box {i + 1}"
        if not isinstance(raw, dict) or "min_m" not in raw or "max_m" not in raw:
            raise ConfigError(f"{where}: needs min_m and max_m")
        lo, hi = _vec3(raw["min_m"], where + " min_m"), _vec3(raw["max_m"], where + " max_m")
        if any(a >= b for a, b in zip(lo, hi)):
            raise ConfigError(f"{where}: min_m must be below max_m on every axis")
        boxes.append(Box(lo, hi, str(raw.get("name", f"box{i + 1}"))))
    return World(name=str(data.get("name", Path(source).stem)), boxes=tuple(boxes), source=source)


def resolve_world_path(name_or_path: str, worlds_dir: Path) -> Path:
    p = Path(name_or_path)
    if p.suffix == ".toml" or "/" in name_or_path:
        if not p.is_file():
            raise ConfigError(f"world file not found: {name_or_path}")
        return p
    candidate = worlds_dir / f"{name_or_path}.toml"
    if not candidate.is_file():
        names = ", ".join(sorted(q.stem for q in worlds_dir.glob("*.toml"))) or "none"
        raise UserError(f"unknown world {name_or_path!r} (available: {names})")
    return candidate


def load_world(name_or_path: str, worlds_dir: Path | None = None) -> World:
    """Load a world by name (``profiles/worlds/NAME.toml``) or by path."""
    if worlds_dir is None:
        from hapex.config import WORLDS_DIR

        worlds_dir = WORLDS_DIR
    path = resolve_world_path(name_or_path, worlds_dir)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"cannot read world {path}: {e}") from None
    return parse_world(text, str(path))
