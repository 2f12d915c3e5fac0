"""A cheap screen before the collision scene's fcl checks (hapex/core/collision.py).

For a set of capsules at once, the grid cells each capsule's bounding box overlaps; for one
capsule, whether it provably stays clear of every obstacle cell there. The screen only spares
fcl work whose answer is "no contact": a capsule it clears has, by a lower bound on its
distance, no contact with any such cell, and every other capsule goes through fcl exactly as
before, so the hits are the same.
"""

from __future__ import annotations

import math
from collections.abc import Collection

import numpy as np

from hapex.core.grid import GridSpec, Index

# Points along a capsule at most this far apart (the bound loses half of it), and the clearance
# beyond the radius that spares fcl (far beyond fcl's own tolerance).
SCREEN_STEP_M = 0.01
SCREEN_MARGIN_M = 1e-4
# Where the first bound does not clear a capsule, the bound again with points this far apart
# (most capsules near a cell pass within a few millimetres of it, not within 0.1 mm).
SCREEN_FINE_STEP_M = 0.002


def bounding_boxes(
    a_m: np.ndarray, b_m: np.ndarray, radius_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Each capsule's axis-aligned bounding box ``(lo (n, 3), hi (n, 3))``: the same numbers
    as ``min(a, b) - r`` and ``max(a, b) + r`` per coordinate in plain floats."""
    r = radius_m[:, None]
    return np.minimum(a_m, b_m) - r, np.maximum(a_m, b_m) + r


def cell_ranges(lo: np.ndarray, hi: np.ndarray, grid: GridSpec) -> list[tuple[int, ...] | None]:
    """Per bounding box, the cells ``(w0, w1, h0, h1, d0, d1)`` (inclusive) it overlaps once
    grown by :data:`SCREEN_MARGIN_M`, or None where it misses the grid."""
    s = grid.cell_size_m
    origin = np.asarray(grid.origin_m, dtype=float)
    sw, sh, sd = grid.shape
    top = np.array([sd - 1, sw - 1, sh - 1])
    first = np.maximum(np.floor_divide(lo - SCREEN_MARGIN_M - origin, s), 0).astype(np.int64)
    last = np.minimum(np.floor_divide(hi + SCREEN_MARGIN_M - origin, s), top).astype(np.int64)
    ok = (first <= last).all(axis=1)
    out: list[tuple[int, ...] | None] = []
    for i, (f, g) in enumerate(zip(first.tolist(), last.tolist())):
        # (x, y, z) is (d, w, h)
        out.append((f[1], g[1], f[2], g[2], f[0], g[0]) if ok[i] else None)
    return out


def clear_of_cells(
    a_m: np.ndarray,
    b_m: np.ndarray,
    radius_m: float,
    rng: tuple[int, ...] | None,
    mask: np.ndarray,
    grid: GridSpec,
    cell_side_m: float,
    open_cells: Collection[Index] = (),
) -> bool:
    """True when the capsule ``a_m``-``b_m`` provably touches no obstacle cell (``mask``, cubes
    of ``cell_side_m`` at the cell centres) of its range ``rng`` but ``open_cells``: a lower
    bound on the segment's distance to each (:func:`cell_clearance_m`) exceeds the radius by
    :data:`SCREEN_MARGIN_M`. False says nothing."""
    bound = cell_clearance_m(a_m, b_m, rng, mask, grid, cell_side_m, open_cells)
    return bound > radius_m + SCREEN_MARGIN_M


def cell_clearance_m(
    a_m: np.ndarray,
    b_m: np.ndarray,
    rng: tuple[int, ...] | None,
    mask: np.ndarray,
    grid: GridSpec,
    cell_side_m: float,
    open_cells: Collection[Index] = (),
    step_m: float = SCREEN_STEP_M,
    refine: tuple[float, float] | None = None,
) -> float:
    """A lower bound on the distance from the segment ``a_m``-``b_m`` to every obstacle cell
    (``mask``) of the range ``rng`` but ``open_cells`` (inf where there is none): the distance
    at points at most ``step_m`` apart, less half their spacing (a box's distance is
    1-Lipschitz). With ``refine = (limit, fine_step_m)``, the cells whose bound is not above
    ``limit`` are bounded again with points ``fine_step_m`` apart."""
    if rng is None:
        return math.inf
    w0, w1, h0, h1, d0, d1 = rng
    iw, ih, id_ = np.nonzero(mask[w0 : w1 + 1, h0 : h1 + 1, d0 : d1 + 1])
    if iw.size == 0:
        return math.inf
    iw = iw + w0
    ih = ih + h0
    id_ = id_ + d0
    if open_cells:
        keep = np.ones(iw.size, dtype=bool)
        for ow, oh, od in open_cells:
            keep &= (iw != ow) | (ih != oh) | (id_ != od)
        if not keep.all():
            iw, ih, id_ = iw[keep], ih[keep], id_[keep]
            if iw.size == 0:
                return math.inf
    s = grid.cell_size_m
    ox, oy, oz = grid.origin_m
    centres = np.empty((iw.size, 3))
    centres[:, 0] = ox + (id_ + 0.5) * s
    centres[:, 1] = oy + (iw + 0.5) * s
    centres[:, 2] = oz + (ih + 0.5) * s
    d = b_m - a_m
    length = math.sqrt(float(d @ d))
    if refine is None:
        return _bound(a_m, d, length, centres, cell_side_m, step_m)[0]
    # Refined: the cells the first bound does not put beyond the limit, again with the finer
    # points (each cell's bound is a lower bound either way, so is the larger of the two).
    bound, per_cell = _bound(a_m, d, length, centres, cell_side_m, step_m)
    limit, fine_step_m = refine
    if bound > limit:
        return bound
    near = per_cell <= limit
    fine = _bound(a_m, d, length, centres[near], cell_side_m, fine_step_m)[0]
    rest = float(per_cell[~near].min()) if not near.all() else math.inf
    return min(rest, max(float(per_cell[near].min()), fine))


def _bound(
    a_m: np.ndarray,
    d: np.ndarray,
    length: float,
    centres: np.ndarray,
    cell_side_m: float,
    step_m: float,
) -> tuple[float, np.ndarray]:
    """The screen's lower bound over all ``centres`` and per centre."""
    n = max(1, math.ceil(length / step_m))
    pts = a_m + np.linspace(0.0, 1.0, n + 1)[:, None] * d  # spacing length / n
    # Per point and cell: how far outside the cell's box along each axis.
    out = np.abs(pts[:, None, :] - centres[None, :, :])
    out -= cell_side_m / 2.0
    np.maximum(out, 0.0, out=out)
    d2 = np.einsum("pcj,pcj->pc", out, out)
    per_cell = np.sqrt(d2.min(axis=0)) - 0.5 * length / n
    return math.sqrt(float(d2.min())) - 0.5 * length / n, per_cell
