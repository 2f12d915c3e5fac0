"""Distances between segments and boxes (the cheap checks of the reach table).

All points are 3-vectors in one frame (metres). A capsule is a segment plus a radius, so two
capsules overlap when the distance between their segments is below the sum of their radii, and a
capsule overlaps a box when its segment comes closer to the box than its radius. The runtime
collision scene uses python-fcl; these helpers serve the offline reach computation and tests.
"""

from __future__ import annotations

import numpy as np


def segment_segment_distance_m(
    p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray
) -> float:
    """Shortest distance between segments ``p0-p1`` and ``q0-q1`` (exact, clamped
    closest-point parameters; degenerate segments handled as points)."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f = float(d1 @ d1), float(d2 @ d2), float(d2 @ r)
    eps = 1e-12
    if a <= eps and e <= eps:
        return float(np.linalg.norm(r))
    if a <= eps:
        s, t = 0.0, min(max(f / e, 0.0), 1.0)
    else:
        c = float(d1 @ r)
        if e <= eps:
            s, t = min(max(-c / a, 0.0), 1.0), 0.0
        else:
            b = float(d1 @ d2)
            denom = a * e - b * b
            s = min(max((b * f - c * e) / denom, 0.0), 1.0) if denom > eps else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                t, s = 0.0, min(max(-c / a, 0.0), 1.0)
            elif t > 1.0:
                t, s = 1.0, min(max((b - c) / a, 0.0), 1.0)
    return float(np.linalg.norm((p0 + d1 * s) - (q0 + d2 * t)))


def segment_box_distance_m(
    a: np.ndarray, b: np.ndarray, box_min: np.ndarray, box_max: np.ndarray, step_m: float = 0.005
) -> float:
    """Distance from segment ``a-b`` to the axis-aligned box ``[box_min, box_max]`` (0 when
    they touch), sampled along the segment every ``step_m`` at most: the result exceeds the true
    distance by less than ``step_m / 2``."""
    length = float(np.linalg.norm(b - a))
    n = max(2, int(np.ceil(length / step_m)) + 1)
    t = np.linspace(0.0, 1.0, n)[:, None]
    pts = a[None, :] + t * (b - a)[None, :]
    outside = np.maximum(np.maximum(box_min - pts, pts - box_max), 0.0)
    return float(np.min(np.linalg.norm(outside, axis=1)))
