"""Where a straight move takes the stick near space not known free (pure geometry).

A cell is held free once the stick's tip reached its centre with nothing felt (the thesis's
criterion, section 6.3). That feels only the volume the stick swept on its way there. A real
obstacle does not line up with the cells, so a free cell next to one not known free (occupied,
unknown, blocked) can hold a sliver of that neighbour's obstacle that no line crossed. Beside
the probe line that found the cell free (its capsule swept through the centre) such a sliver
reaches at most half a cell less the stick's radius in; past the line's end (the far half of the
cell, where the tip never went) it can reach further, and that is not bounded here (the
ground-truth audit of unaligned worlds measured slivers of up to 24.2 mm in 6 cm cells: ``hapex
bench explore``'s ``against_truth_reach_m``). A transit whose stick passes nearer than that to
such a cell can meet the sliver, and at transit speed the stop takes several times a probe's
travel (BENCHMARKS 3c: 22 mm and 30 N lateral at 0.175 m/s on a 1 cm table leg, past the
OMD-20-SE-40N's 20 N lateral range). The runtime flies those stretches of a transit at the speed
a probe enters an unknown cell (:mod:`hapex.runtime.motion.near_zones`); this module says where
along the line they are.

The stick is a capsule (its axis from ``a`` to ``b`` relative to the tip, its radius) carried
along the move with its orientation fixed (a straight move holds the tool's orientation). The
tip's path is sampled every ``step_m`` and the axis every ``step_m``; a sample counts as near
when its distance less half a sample's diagonal is under the limit, so no stretch nearer than
the limit is left out.
"""

from __future__ import annotations

import numpy as np

STEP_M = 0.005


def _samples(a: np.ndarray, b: np.ndarray, step_m: float) -> np.ndarray:
    n = max(2, int(np.ceil(float(np.linalg.norm(b - a)) / step_m)) + 1)
    return np.asarray(a + np.linspace(0.0, 1.0, n)[:, None] * (b - a))


def near_intervals_m(
    start_m: np.ndarray,
    target_m: np.ndarray,
    stick_a_rel_m: np.ndarray,
    stick_b_rel_m: np.ndarray,
    radius_m: float,
    boxes_lo_m: np.ndarray,
    boxes_hi_m: np.ndarray,
    within_m: float,
    step_m: float = STEP_M,
) -> tuple[tuple[float, float], ...]:
    """Arc-length intervals (from ``start_m``, metres) of the tip's line along which the
    stick's capsule comes within ``within_m`` of one of the boxes (``boxes_lo_m``,
    ``boxes_hi_m``: K x 3 corners). Each interval reaches a sample step beyond its outermost
    near samples, so it covers every point between a far sample and a near one."""
    start = np.asarray(start_m, dtype=float)
    delta = np.asarray(target_m, dtype=float) - start
    length = float(np.linalg.norm(delta))
    lo_b = np.asarray(boxes_lo_m, dtype=float).reshape(-1, 3)
    hi_b = np.asarray(boxes_hi_m, dtype=float).reshape(-1, 3)
    if length < 1e-9 or len(lo_b) == 0:
        return ()
    slack_m = step_m * np.sqrt(2.0) / 2.0
    reach_m = radius_m + within_m + slack_m
    axis = _samples(np.asarray(stick_a_rel_m, float), np.asarray(stick_b_rel_m, float), step_m)
    n = max(2, int(np.ceil(length / step_m)) + 1)
    s = np.linspace(0.0, length, n)
    tips = start + (s / length)[:, None] * delta
    pts = tips[:, None, :] + axis[None, :, :]  # (n, m, 3)
    # Only the boxes the whole swept volume (grown by the reach) meets.
    lo_all = pts.reshape(-1, 3).min(axis=0) - reach_m
    hi_all = pts.reshape(-1, 3).max(axis=0) + reach_m
    keep = np.all(lo_b <= hi_all, axis=1) & np.all(hi_b >= lo_all, axis=1)
    lo_b, hi_b = lo_b[keep], hi_b[keep]
    if len(lo_b) == 0:
        return ()
    near = np.zeros(n, dtype=bool)
    for box_lo, box_hi in zip(lo_b, hi_b):
        d = np.maximum(np.maximum(box_lo - pts, pts - box_hi), 0.0)
        near |= np.linalg.norm(d, axis=-1).min(axis=1) < reach_m
    out: list[tuple[float, float]] = []
    k = 0
    while k < n:
        if not near[k]:
            k += 1
            continue
        j = k
        while j + 1 < n and near[j + 1]:
            j += 1
        out.append((max(0.0, s[k] - step_m), min(length, s[j] + step_m)))
        k = j + 1
    return tuple(out)
