"""Which two contacts of two stick directions, down one line, prove the tip met the terrain
(the pairs of :mod:`hapex.core.tip_evidence`), with the stick's radius.

**The stick's radius in the pairs.** The pair argument above takes the body for a line; it
is a cylinder of the tip's radius ``r``, so two pitches of one heading over an edge just behind
the tip agree far better than ``delta`` times their tangents' step (the seed-17 case above).
Exactly: a point of the terrain ``b`` behind the tip along the heading and ``c`` across it
(``|c| < r``; farther across the body passes beside it) meets a body pitched ``p`` when the
tip is ``b tan(p) - sqrt(r^2 - c^2) / cos(p)`` under it; an edge is a row of such points. So
for pitches ``p1 < p2`` of one heading, every point of the terrain at least ``rho`` from the
tip's line (``b^2 + c^2 >= rho^2``) gives the shallower stick a contact higher by at least
``pair_side_step_m(p1, p2)`` (the least over ``c`` of ``sqrt(rho^2 - c^2) (tan p2 - tan p1) -
sqrt(r^2 - c^2) (1 / cos p2 - 1 / cos p1)``), and the steeper stick's contact is the higher of
the two only for what lies within the tip's radius. Hence: when the shallower stick's contact is
higher than the steeper's by less than that step (less ``PAIR_SINK_M``, what the two sticks'
sinking in before the force threshold may differ by), the steeper stick met nothing farther
than ``rho`` from its line: the contact is the terrain's within ``rho = r + PAIR_REACH_M`` of
the line (the tip's own sphere is ``r`` wide). 30 and 45 degrees down, 6 mm radius: the step
is 1.8 mm (not the 3 mm tolerance: an edge 7 mm behind gives them 1.5 mm apart, box family
seed 17); 15 and 50: 4.0 mm; 45 and 50: 0.7 mm, too little to tell a tip from a side
(``independent`` refuses the pair).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

# The least step in tan(pitch) between two sticks of one heading whose agreeing contacts confirm
# each other (see the module doc): 15 and 30 degrees down differ by 0.31, 30 and 45 by 0.42.
CONFIRM_MIN_TAN_STEP = 0.3
# The stick's radius (see the module doc): a confirmed pair met the terrain
# within the tip's radius and this of its line; the two sticks' sinking in before the force
# threshold differs by up to this (2 N lateral, 4 N axial at 2000 N/m: 1.0 mm at 15 degrees
# down, 1.6 mm at 50; the box family's tip pairs at 30 and 45 down differed by -0.5 to 0.8 mm).
PAIR_REACH_M = 0.002
PAIR_SINK_M = 0.0005
# Two descents are on one line within this (the shift test's own tolerance).
SAME_LINE_M = 0.0005
# The stick's radius the pairs assume when the caller does not say (the sim profile's).
TIP_RADIUS_M = 0.006
# Steeper than this the stick counts as straight down (its body over the tip).
STRAIGHT_DOWN_MIN_PITCH_DEG = 80.0
# The same heading, within this.
SAME_HEADING_DEG = 2.0


def pitch_deg(axis_base: np.ndarray) -> float:
    """How far down the stick points (degrees; negative: up)."""
    a = np.asarray(axis_base, float)
    return math.degrees(math.asin(max(-1.0, min(1.0, -float(a[2]) / float(np.linalg.norm(a))))))


def heading_deg(axis_base: np.ndarray) -> float:
    """Where the stick points, seen from above (degrees from base +x, left positive)."""
    a = np.asarray(axis_base, float)
    return math.degrees(math.atan2(float(a[1]), float(a[0])))


def pair_side_step_m(
    pitch_a_deg: float, pitch_b_deg: float, tip_radius_m: float = TIP_RADIUS_M
) -> float:
    """How much higher than the steeper one the shallower of two sticks of one heading touches
    any point of the terrain at least ``tip_radius_m + PAIR_REACH_M`` from the tip's line, at
    the least (see the module doc; the least over the point's offset across the body)."""
    lo, hi = sorted((pitch_a_deg, pitch_b_deg))
    dt = math.tan(math.radians(hi)) - math.tan(math.radians(lo))
    ds = 1.0 / math.cos(math.radians(hi)) - 1.0 / math.cos(math.radians(lo))
    r, rho = tip_radius_m, tip_radius_m + PAIR_REACH_M
    c = np.linspace(0.0, r, 601)
    return float(np.min(np.sqrt(rho * rho - c * c) * dt - np.sqrt(r * r - c * c) * ds))


def _pair_window_m(pa: float, pb: float, tip_radius_m: float) -> float:
    """The most the shallower stick's contact may be above the steeper's for the pair to
    confirm (a side's is above it by ``pair_side_step_m`` at least, less the sinking in)."""
    return pair_side_step_m(pa, pb, tip_radius_m) - PAIR_SINK_M


def independent(axis_a: np.ndarray, axis_b: np.ndarray, tip_radius_m: float = TIP_RADIUS_M) -> bool:
    """Whether agreeing contacts of sticks along ``axis_a`` and ``axis_b`` can prove the tip's:
    one straight down, or one heading at pitches far enough apart that a side contact lifts
    the shallower one by more than what the sinking in blurs, twice (see the module doc;
    :func:`pair_agrees` then says whether two contacts do)."""
    pa, pb = pitch_deg(axis_a), pitch_deg(axis_b)
    if max(pa, pb) >= STRAIGHT_DOWN_MIN_PITCH_DEG:
        return True
    dh = (heading_deg(axis_a) - heading_deg(axis_b) + 180.0) % 360.0 - 180.0
    if abs(dh) > SAME_HEADING_DEG:
        return False
    step = abs(math.tan(math.radians(pa)) - math.tan(math.radians(pb)))
    return step >= CONFIRM_MIN_TAN_STEP and _pair_window_m(pa, pb, tip_radius_m) >= PAIR_SINK_M


def pair_agrees(
    z_a_m: float,
    axis_a: Sequence[float],
    z_b_m: float,
    axis_b: Sequence[float],
    tip_radius_m: float = TIP_RADIUS_M,
) -> bool:
    """Whether contacts at tip heights ``z_a_m`` and ``z_b_m`` of sticks along ``axis_a`` and
    ``axis_b`` (:func:`independent` directions, down one line) show the tip met the terrain
    within ``tip_radius_m + PAIR_REACH_M`` of the line: one straight down, or of one heading
    the shallower's contact above the steeper's by less than a side's would be
    (``pair_side_step_m`` less ``PAIR_SINK_M``; see the module doc)."""
    pa, pb = pitch_deg(np.asarray(axis_a)), pitch_deg(np.asarray(axis_b))
    if max(pa, pb) >= STRAIGHT_DOWN_MIN_PITCH_DEG:
        return True
    z_shallow, z_steep = (z_a_m, z_b_m) if pa <= pb else (z_b_m, z_a_m)
    return z_shallow - z_steep <= _pair_window_m(pa, pb, tip_radius_m)


def same_line(a: tuple[float, float] | None, b: tuple[float, float] | None) -> bool:
    """Whether two descents went down one line (``None``: the line not known, taken as one)."""
    if a is None or b is None:
        return True
    return math.hypot(a[0] - b[0], a[1] - b[1]) <= SAME_LINE_M


def one_edge_explains(
    zs_m: Sequence[float],
    axes: Sequence[Sequence[float]],
    tip_radius_m: float = TIP_RADIUS_M,
    reach_m: float = 0.30,
    step_deg: float = 0.1,
) -> bool:
    """Whether one straight horizontal edge at least ``tip_radius_m + PAIR_REACH_M`` from the
    line could have met the bodies of sticks along ``axes`` at the tip heights ``zs_m`` (within
    twice ``PAIR_SINK_M``): the three headings' rule with the stick's radius (see
    :mod:`hapex.core.tip_evidence`). An edge square to ``n`` at ``delta`` behind the line meets
    a body of heading ``h`` (``h . n = cos a > 0``; else it cannot: its body trails away) when
    the tip is at ``z_e - delta t + r sqrt(1 + t^2)``, ``t = tan(p) / cos(a)``; for each
    edge direction (every ``step_deg``) the spread of ``z + delta t - r sqrt(1 + t^2)`` over
    the sticks is convex and piecewise linear in ``delta``, so its least over ``delta`` is at
    an end or where two of them cross. Two edges of one top at one height are not excluded."""
    r, rho = tip_radius_m, tip_radius_m + PAIR_REACH_M
    z = np.asarray(zs_m, float)
    a = np.asarray(axes, float)
    a = a / np.linalg.norm(a, axis=1)[:, None]
    horiz = np.linalg.norm(a[:, :2], axis=1)
    h = a[:, :2] / horiz[:, None]
    tan_p = -a[:, 2] / horiz
    th = np.radians(np.arange(0.0, 360.0, step_deg))
    n = np.stack([np.cos(th), np.sin(th)], axis=1)  # (k, 2)
    cos_a = n @ h.T  # (k, m)
    ok = np.all(cos_a > 1e-6, axis=1)
    if not np.any(ok):
        return False
    t = tan_p[None, :] / cos_a[ok]  # (k', m)
    base = z[None, :] - r * np.sqrt(1.0 + t * t)  # the edge's height less delta t, per stick
    cands = [np.full(t.shape[0], rho), np.full(t.shape[0], reach_m)]
    m = t.shape[1]
    for i in range(m):
        for j in range(i + 1, m):
            dt = t[:, i] - t[:, j]
            with np.errstate(divide="ignore", invalid="ignore"):
                d = (base[:, j] - base[:, i]) / dt
            cands.append(np.where(np.isfinite(d), np.clip(d, rho, reach_m), rho))
    best = np.inf
    for d in cands:
        vals = base + d[:, None] * t
        best = min(best, float(np.min(vals.max(axis=1) - vals.min(axis=1))))
    return best <= 2.0 * PAIR_SINK_M
