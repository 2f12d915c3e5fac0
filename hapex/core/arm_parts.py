"""The small shared pieces of the arm model (:mod:`hapex.core.kinematics`): angle wrapping,
the collision capsules and their parts. Pure."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np

TWO_PI = 2.0 * math.pi


def wrap_pi(angle_rad: np.ndarray | float) -> np.ndarray:
    """Angles wrapped into [-pi, pi)."""
    return (np.asarray(angle_rad, dtype=float) + math.pi) % TWO_PI - math.pi


def _norm(v: np.ndarray) -> float:
    """``float(np.linalg.norm(v))`` of a 1-D float vector, computed as numpy computes it
    (``sqrt(v.dot(v))``: the same number) without its argument checks (3 us a call, six to
    eight calls an IK solve)."""
    return math.sqrt(v.dot(v))


class Part(Enum):
    """Which part of the moving robot a collision capsule belongs to."""

    ARM = "arm"
    TOOL = "tool"  # handle and sensor
    STICK = "stick"


@dataclass(frozen=True, eq=False)
class Capsule:
    """A segment ``a_m``-``b_m`` (base frame, metres) swept by a sphere of ``radius_m``."""

    name: str
    part: Part
    a_m: np.ndarray
    b_m: np.ndarray
    radius_m: float


def _capsule(name: str, part: Part, a_m: np.ndarray, b_m: np.ndarray, radius_m: float) -> Capsule:
    """``Capsule(name, part, a_m, b_m, radius_m)`` without the frozen dataclass's checked
    ``__init__`` (the control loop builds nine per step): the same fields, the same object."""
    c = object.__new__(Capsule)
    c.__dict__.update(name=name, part=part, a_m=a_m, b_m=b_m, radius_m=radius_m)
    return c


@dataclass(frozen=True)
class _CapsuleSpec:
    name: str
    part: Part
    frame_id: int
    a_link_m: np.ndarray
    b_link_m: np.ndarray
    radius_m: float
