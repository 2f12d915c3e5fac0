"""Where a stick touch during a joint move can be placed: in which cell, if one alone can hold it.

A joint move (a reorientation, a turn of the tool, a re-seat) swings the whole stick, not only
its tip, and the 3-axis sensor says how hard the stick was pushed, not where along it. What
the motion itself says: the world is still, so the touched point lies inside the stick at the
pose where the contact was read, and no deeper than a light press inside the stick at every
pose of the move where the stick was free (the force under half of both thresholds: the
contact monitor's own test of a stick free again), those poses taken a while before their
reading (the reading lags the pose: the DAQ's filter and the sample's age; the simulated rig's
touches are read 16 to 22 ms after they begin, BENCHMARKS.md 4).

So the touch is in the **new space**: the points the stick at the contact holds deeper than
any free pose held them (by :data:`DEEPER_M`: the force rose from under half the threshold to
over it), and that no free pose held deeper than :data:`MARGIN_M` (what a force under half
the threshold may have pressed in unread). That space is sampled (points every
:data:`STEP_M` through the capsule) and its cells collected. The touch is placed only when
every sample lies inside the grid in one cell: it is in that cell whatever point of the new
space it is. It is the **tip** when the new space lies within the tip's sphere (grown by the
margin), else the stick's **body**. Anything else (new space in two cells, or outside the
grid, where the map holds nothing) is not placed, and the reason says which cells it could be
in. A straight joint move is not a straight line of the stick: its body sweeps sideways too
(1.5 mm along its whole length over the last 50 ms of a 2.5 cm push along the axis, on the
simulated rig), so a joint move's touch is seldom placed: a touch on the body is as possible.

Pure: numbers in, a :class:`JointTouchPlace` out.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hapex.core.grid import GridSpec, Index

#: What a force under half of the contact thresholds may have pressed the stick into something
#: unread (0.5 mm at the simulated rig's 2000 N/m for 1 N; twice that, and again for the
#: tracking between the reading and the pose).
MARGIN_M = 0.002
#: How much deeper than at any free pose the stick must hold a point at the contact for the
#: touch to be there (0.5 mm at 2000 N/m between half the threshold and the threshold; less,
#: so a stiffer tool's touch is not missed).
DEEPER_M = 0.00025
#: Spacing of the samples through the capsule at the contact.
STEP_M = 0.0015


@dataclass(frozen=True)
class Stick:
    """The stick as a capsule: from ``a_m`` (the sensor end) to ``b_m`` (the tip)."""

    a_m: np.ndarray
    b_m: np.ndarray
    radius_m: float


@dataclass(frozen=True)
class JointTouchPlace:
    """Where a joint move's touch is: ``cell`` (None when it cannot be placed in one cell),
    ``part`` (``"tip"`` or ``"body"``, '' when not placed), and why, in words."""

    cell: Index | None
    part: str
    detail: str
    cells: tuple[Index, ...] = ()  # the cells the new space reaches (inside the grid)
    outside_grid: bool = False


def capsule_samples(stick: Stick, step_m: float = STEP_M) -> np.ndarray:
    """Points through the capsule's volume, every ``step_m`` (its axis from one end cap to the
    other, discs of points across it)."""
    a = np.asarray(stick.a_m, float)
    b = np.asarray(stick.b_m, float)
    r = stick.radius_m
    axis = b - a
    length = float(np.linalg.norm(axis))
    u = axis / length if length > 1e-12 else np.array([0.0, 0.0, 1.0])
    helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(u, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    k = int(np.floor(r / step_m))
    offs = [(i * step_m, j * step_m) for i in range(-k, k + 1) for j in range(-k, k + 1)]
    disc = np.array([i * e1 + j * e2 for i, j in offs if i * i + j * j <= r * r])
    ts = np.arange(-r, length + r + step_m / 2, step_m)
    pts = (a + ts[:, None] * u)[:, None, :] + disc[None, :, :]
    pts = pts.reshape(-1, 3)
    return pts[_distance_to_segment(pts, a, b) <= r]


def _distance_to_segment(pts: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    n2 = float(np.dot(ab, ab))
    t = np.clip((pts - a) @ ab / n2, 0.0, 1.0) if n2 > 1e-18 else np.zeros(len(pts))
    return np.asarray(np.linalg.norm(pts - (a + t[:, None] * ab), axis=1))


def new_space(at_contact: Stick, free: Sequence[Stick], margin_m: float = MARGIN_M) -> np.ndarray:
    """Samples of the stick at the contact where something could have met it (see the module
    doc): no free pose's stick held them deeper than ``margin_m``, and the stick at the contact
    holds them deeper than any free pose did (by :data:`DEEPER_M`: the force rose from under
    half the threshold to over it, so the stick pressed further in)."""
    pts = capsule_samples(at_contact)
    if len(pts) == 0:
        return pts
    r = at_contact.radius_m
    depth = r - _distance_to_segment(pts, np.asarray(at_contact.a_m), np.asarray(at_contact.b_m))
    most = np.full(len(pts), -np.inf)
    for s in free:
        d = s.radius_m - _distance_to_segment(pts, np.asarray(s.a_m), np.asarray(s.b_m))
        np.maximum(most, d, out=most)
    return pts[(most < margin_m) & (depth > most + DEEPER_M)]


def place_joint_touch(
    grid: GridSpec, at_contact: Stick, free: Sequence[Stick], margin_m: float = MARGIN_M
) -> JointTouchPlace:
    """Where the touch of a joint move is (see the module doc): ``free`` are the stick's poses
    while it was free, before the contact."""
    pts = new_space(at_contact, free, margin_m)
    if len(pts) == 0:
        return JointTouchPlace(
            None, "", "no space the stick entered after it was last free: nothing to place"
        )
    cells: set[Index] = set()
    outside = False
    for p in pts:
        c = grid.index_of((float(p[0]), float(p[1]), float(p[2])))
        if c is None:
            outside = True
        else:
            cells.add(c)
    listed = tuple(sorted(cells))
    if outside or len(cells) != 1:
        where = ", ".join(str(c) for c in listed[:4]) + (" and more" if len(listed) > 4 else "")
        out = " and outside the grid" if outside else ""
        return JointTouchPlace(
            None,
            "",
            f"the space the stick entered after it was last free reaches {where or 'no cell'}"
            f"{out}: the touch cannot be placed in one cell",
            listed,
            outside,
        )
    cell = listed[0]
    tip = np.asarray(at_contact.b_m, float)
    near_tip = np.linalg.norm(pts - tip, axis=1) <= at_contact.radius_m + margin_m
    part = "tip" if bool(np.all(near_tip)) else "body"
    return JointTouchPlace(
        cell, part, f"the stick's {part} entered only {cell} after it was last free", listed
    )
