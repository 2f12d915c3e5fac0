"""Ground-truth audits of a simulated run (benchmarks and tests only; the runtime never sees
the world): did any part of the arm other than the stick ever touch a world box?

The configurations are checked in chunks with numpy (the same arithmetic per point as one at a
time), and a configuration repeated on consecutive steps (the arm at rest) is checked once."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from hapex.core.grid import GridSpec
from hapex.core.kinematics import ArmModel, Part
from hapex.core.world import World

_POINTS_PER_CAPSULE = 9
_CHUNK = 1024  # configurations per numpy pass


def _signed_distance(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    center = (lo + hi) / 2.0
    half = (hi - lo) / 2.0
    d = np.abs(points - center) - half
    return np.linalg.norm(np.maximum(d, 0.0), axis=-1) + np.minimum(d.max(axis=-1), 0.0)


def arm_world_contacts(
    model: ArmModel, joint_path: Iterable[Sequence[float]], world: World, every: int = 1
) -> list[tuple[int, str, str]]:
    """(step, capsule, box) for every recorded configuration in which an arm link or the tool
    handle/sensor (not the stick) intersects a world box. Capsules are sampled at a few points
    along their axis (spacing well under their radius, so no overlap is missed by more than a
    few millimetres)."""
    if not world.boxes:
        return []
    boxes = [(np.asarray(b.min_m), np.asarray(b.max_m), b.name) for b in world.boxes]
    # Runs of equal consecutive configurations: (first q, its steps).
    runs: list[tuple[tuple[float, ...], list[int]]] = []
    for k, q in enumerate(joint_path):
        if k % every:
            continue
        qt = tuple(float(v) for v in q)
        if runs and runs[-1][0] == qt:
            runs[-1][1].append(k)
        else:
            runs.append((qt, [k]))
    hits: list[tuple[int, str, str]] = []
    for start in range(0, len(runs), _CHUNK):
        hits.extend(_chunk_hits(model, runs[start : start + _CHUNK], boxes))
    return hits


def _chunk_hits(
    model: ArmModel,
    runs: list[tuple[tuple[float, ...], list[int]]],
    boxes: list[tuple[np.ndarray, np.ndarray, str]],
) -> list[tuple[int, str, str]]:
    names: list[str] = []
    a_rows, b_rows, radii = [], [], []
    for i, (q, _steps) in enumerate(runs):
        caps = [
            c
            for c in model.collision_capsules(np.asarray(q, dtype=float))
            if c.part is not Part.STICK
        ]
        if i == 0:
            names = [c.name for c in caps]
            radii = [c.radius_m for c in caps]
        a_rows.append([c.a_m for c in caps])
        b_rows.append([c.b_m for c in caps])
    if not runs:
        return []
    a = np.asarray(a_rows, dtype=float)[:, :, None, :]  # (n, caps, 1, 3)
    b = np.asarray(b_rows, dtype=float)[:, :, None, :]
    s = np.linspace(0.0, 1.0, _POINTS_PER_CAPSULE)[:, None]
    pts = a + s * (b - a)  # (n, caps, points, 3)
    r = np.asarray(radii, dtype=float)
    # (n, caps, boxes): the capsule's axis comes within its radius of the box.
    touch = np.stack(
        [_signed_distance(pts, lo, hi).min(axis=-1) < r for lo, hi, _name in boxes], axis=-1
    )
    hits: list[tuple[int, str, str]] = []
    for i, c, j in np.argwhere(touch):
        for k in runs[int(i)][1]:
            hits.append((k, names[int(c)], boxes[int(j)][2]))
    hits.sort(key=lambda h: h[0])  # stable: per step, capsules then boxes in their order
    return hits


def reach_into_cell_m(lo_m: Sequence[float], hi_m: Sequence[float], world: World) -> float:
    """How far the world's boxes reach into the cell ``[lo_m, hi_m]``: the largest distance
    from the cell's boundary of a point inside a box (0 when none enters it; half the cell's
    side when one covers its centre). A cell the tip reached the centre of without a touch,
    which the truth calls occupied, holds a *sliver* of this depth that no probe line crossed
    (README, "What free promises")."""
    lo, hi = np.asarray(lo_m, dtype=float), np.asarray(hi_m, dtype=float)
    center = (lo + hi) / 2.0
    best = 0.0
    for b in world.boxes:
        a = np.maximum(np.asarray(b.min_m, dtype=float), lo)
        z = np.minimum(np.asarray(b.max_m, dtype=float), hi)
        if np.any(z <= a):
            continue
        # Per axis: the point of [a, z] farthest from the cell's faces is the one nearest the
        # centre; the depth is the smallest of those per-axis distances.
        nearest = np.clip(center, a, z)
        depth = float(np.min(np.minimum(nearest - lo, hi - nearest)))
        best = max(best, depth)
    return best


def sliver_depths_m(grid: GridSpec, world: World, cells: Iterable[Sequence[int]]) -> list[float]:
    """:func:`reach_into_cell_m` of each cell (``(w, h, d)``), rounded to 0.1 mm."""
    return [
        round(reach_into_cell_m(*grid.cell_bounds_m((c[0], c[1], c[2])), world), 4) for c in cells
    ]
