"""One world box's contact force on the simulated stick, in the same numbers as
``hapex.sim.contact.box_contact`` (bit for bit: tests/test_sim_speed.py), made faster for
:mod:`hapex.runtime.sim_force`: the box's shape formed once, the normal only at the deepest
point, and the least signed distance kept where there is no contact."""

from __future__ import annotations

import math

import numpy as np

from hapex.core.world import Box
from hapex.sim.contact import _SAMPLES

_S = np.linspace(0.0, 1.0, _SAMPLES)[:, None]


def _signed_distance_only(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The signed distances of :func:`hapex.sim.contact._signed_distance` (the same
    operations, so the same numbers), without the normals."""
    center = (lo + hi) / 2.0
    half = (hi - lo) / 2.0
    d = np.abs(points - center) - half
    outside = np.linalg.norm(np.maximum(d, 0.0), axis=1)
    inside = np.minimum(d.max(axis=1), 0.0)
    return outside + inside


class BoxShape:
    """A world box's corners and centre as the contact model forms them, made once."""

    __slots__ = ("lo", "hi", "center", "half", "lo_l", "hi_l", "center_l")

    def __init__(self, box: Box) -> None:
        self.lo, self.hi = np.asarray(box.min_m), np.asarray(box.max_m)
        self.center = (self.lo + self.hi) / 2.0
        self.half = (self.hi - self.lo) / 2.0
        self.lo_l: list[float] = self.lo.tolist()
        self.hi_l: list[float] = self.hi.tolist()
        self.center_l: list[float] = self.center.tolist()


def box_contact_force(
    shape: BoxShape, a_m: np.ndarray, b_m: np.ndarray, radius_m: float, k: float
) -> tuple[list[float], float] | None:
    """``hapex.sim.contact.box_contact``'s force and depth, the same numbers: the signed
    distances of the stick's points by the same array operations (``np.linalg.norm`` along an
    axis is ``sqrt((x*x + y*y) + z*z)``, the order Python's floats repeat), and the normal
    only at the deepest point, in plain floats (the same operations on the same numbers)."""
    return box_contact_force_sd(shape, a_m, b_m, a_m.tolist(), b_m.tolist(), radius_m, k)[0]


def box_contact_force_sd(
    shape: BoxShape,
    a_m: np.ndarray,
    b_m: np.ndarray,
    a: list[float],
    b: list[float],
    radius_m: float,
    k: float,
) -> tuple[tuple[list[float], float] | None, float | None]:
    """:func:`box_contact_force` (``a``, ``b``: the ends as lists), and, where it found no
    contact from the stick's points, their least signed distance to the box (None where the
    extents alone said no contact, or where it found one)."""
    lo, hi = shape.lo_l, shape.hi_l
    for i in range(3):
        if max(a[i], b[i]) + radius_m < lo[i] or min(a[i], b[i]) - radius_m > hi[i]:
            return None, None
    pts = a_m + _S * (b_m - a_m)
    d = np.abs(pts - shape.center) - shape.half
    m = np.maximum(d, 0.0)
    outside = np.sqrt(np.add.reduce(m * m, axis=1))
    inside = np.minimum(d.max(axis=1), 0.0)
    sd = outside + inside
    depth = radius_m - sd
    j = int(np.argmax(depth))
    dj = float(depth[j])
    if dj <= 0.0:
        return None, float(sd.min())
    p = pts[j].tolist()
    n = [p[i] - min(max(p[i], lo[i]), hi[i]) for i in range(3)]  # p - clip(p, lo, hi)
    norm = math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    if norm > 1e-12:
        unit = [n[0] / norm, n[1] / norm, n[2] / norm]
    else:
        dd = d[j].tolist()
        axis = dd.index(max(dd))  # np.argmax: the first of equal values
        c = p[axis] - shape.center_l[axis]
        unit = [0.0, 0.0, 0.0]
        unit[axis] = -1.0 if c < 0.0 else 1.0  # np.sign, 0 taken as 1
    kd = k * dj
    return ([kd * unit[0], kd * unit[1], kd * unit[2]], dj), None
