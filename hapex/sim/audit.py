"""Ground-truth audits of a simulated run (benchmarks and tests only; the runtime never sees
the world): did any part of the arm other than the stick ever touch a world box?"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from hapex.core.kinematics import ArmModel, Part
from hapex.core.world import World

_POINTS_PER_CAPSULE = 9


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
    s = np.linspace(0.0, 1.0, _POINTS_PER_CAPSULE)[:, None]
    hits: list[tuple[int, str, str]] = []
    for k, q in enumerate(joint_path):
        if k % every:
            continue
        for cap in model.collision_capsules(np.asarray(q, dtype=float)):
            if cap.part is Part.STICK:
                continue
            pts = cap.a_m + s * (cap.b_m - cap.a_m)
            for lo, hi, name in boxes:
                if float(_signed_distance(pts, lo, hi).min()) < cap.radius_m:
                    hits.append((k, cap.name, name))
    return hits
