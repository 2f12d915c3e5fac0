"""Contact model of the simulated rig: the stick pressing into world boxes.

The stick is a capsule from the sensor (``a``) to the tip (``b``). For each box, the deepest
point of the stick inside the box (signed distance of points along the stick axis, minus the
stick radius) gives a penetration depth; the box pushes back with a linear spring along the
outward normal of the face nearest that point: ``F = k * depth * n`` (base frame, newtons).

The force reaches the sensor through the tool: the stick is a lever pivoting in the tool frame,
so a lateral push on the stick reads as a lateral force in the opposite direction at the dome,
while an axial push passes straight through (thesis 2.5.2). That lever is the fixed map
``LEVER = diag(-1, -1, 1)`` applied in the tool frame (z along the stick), to contact force and
stick weight alike, so calibration sees one consistent frame: ``R_base_dome = R_base_tool LEVER``.

**What the model assumes, and where each figure comes from** (BENCHMARKS.md, section 4):

- ``k`` (``[sensor] contact_stiffness_n_per_m``, 2000 N/m) stands for the whole series
  compliance between the arm and the obstacle: the stick bending, the sensor's silicone dome
  under the stick's cap, the frame and the obstacle. **It has no source.** The facts that would
  give it are not at hand: the OMD-20-SE-40N datasheet's deformation at nominal capacity could
  not be retrieved here (hardware.md gives only its counts per newton), the thesis names
  neither the stick's material nor its diameter or free length (the profile's 0.30 m x 6 mm
  stick is this project's), and no recording of a contact of this tool exists (shared/data
  holds streams of other sensors, an OMD-45-FH-2000N and a 6-axis unit, with no record of
  what loaded them or how far they moved). The one bound the facts give: the thesis's real
  arm travelled up to 5 mm after the 2 N threshold without harm to the tool (6.4.2), and the
  dome's nominal lateral capacity is 20 N (hardware.md), so ``2 N + k * 5 mm <= 20 N`` if
  the lever ratio is 1, i.e. ``k <= 3600 N/m``: 2000 N/m lies under it; that does not pin it.
- one spring for every direction; the thesis says the real tool is **stiffer along the stick**
  (it "does not have any way to bend" and meets the hard limit of the nuts that bound the
  dome's travel, 2.5.2 and 6.4.2), so axial forces after a stop are likely higher on the real
  tool than here; that hard limit is not modelled (its travel is not given);
- no damping, no friction (the force is along the nearest face's normal), rigid obstacles;
- the lever's ratio is 1: the readings (and the thesis's 2 N / 4 N thresholds on them) are the
  dome's, calibrated as the thesis calibrated them.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from hapex.core.stick_force import LEVER
from hapex.core.world import Box, World

GRAVITY_MPS2 = 9.81
_SAMPLES = 65


@dataclass(frozen=True)
class StickContact:
    force_base_n: np.ndarray
    depth_m: float
    point_m: np.ndarray | None
    box: str = ""


def _signed_distance(
    points: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance of points to an axis-aligned box (negative inside) and outward normals."""
    center = (lo + hi) / 2.0
    half = (hi - lo) / 2.0
    d = np.abs(points - center) - half
    outside = np.linalg.norm(np.maximum(d, 0.0), axis=1)
    inside = np.minimum(d.max(axis=1), 0.0)
    sd = outside + inside
    # Normal: outside -> from the clamped point; inside -> the nearest face's axis.
    clamped = np.clip(points, lo, hi)
    n_out = points - clamped
    norms = np.linalg.norm(n_out, axis=1)
    axis = np.argmax(d, axis=1)
    n_in = np.zeros_like(points)
    sign = np.sign(points[np.arange(len(points)), axis] - center[axis])
    sign[sign == 0] = 1.0
    n_in[np.arange(len(points)), axis] = sign
    normals = np.where((norms > 1e-12)[:, None], n_out / np.maximum(norms, 1e-12)[:, None], n_in)
    return sd, normals


def box_contact(
    box: Box, a_m: np.ndarray, b_m: np.ndarray, radius_m: float, stiffness_n_per_m: float
) -> StickContact | None:
    lo, hi = np.asarray(box.min_m), np.asarray(box.max_m)
    # Quick reject: capsule bounding box against the box.
    cap_lo = np.minimum(a_m, b_m) - radius_m
    cap_hi = np.maximum(a_m, b_m) + radius_m
    if np.any(cap_hi < lo) or np.any(cap_lo > hi):
        return None
    s = np.linspace(0.0, 1.0, _SAMPLES)[:, None]
    pts = a_m + s * (b_m - a_m)
    sd, normals = _signed_distance(pts, lo, hi)
    depth = radius_m - sd
    i = int(np.argmax(depth))
    if depth[i] <= 0.0:
        return None
    f = stiffness_n_per_m * float(depth[i]) * normals[i]
    return StickContact(f, float(depth[i]), pts[i], box.name)


def stick_contact(
    world: World, a_m: np.ndarray, b_m: np.ndarray, radius_m: float, stiffness_n_per_m: float
) -> StickContact:
    """Total spring force of every box the stick presses into."""
    total = np.zeros(3)
    deepest: StickContact | None = None
    for box in world.boxes:
        c = box_contact(box, a_m, b_m, radius_m, stiffness_n_per_m)
        if c is None:
            continue
        total += c.force_base_n
        if deepest is None or c.depth_m > deepest.depth_m:
            deepest = c
    if deepest is None:
        return StickContact(total, 0.0, None)
    return StickContact(total, deepest.depth_m, deepest.point_m, deepest.box)


def touched_point(
    boxes: Iterable[Box], a_m: np.ndarray, b_m: np.ndarray, samples: int = 1001
) -> tuple[tuple[float, float, float], str] | None:
    """Where the stick touches the world (ground truth for audits, not the force): the point of
    the boxes nearest the stick's axis from ``a_m`` to ``b_m`` (sampled every ``|b - a| /
    (samples - 1)``, 0.3 mm on the 0.36 m capsule), and that box's name; None without boxes.
    At the first sample of a touch the stick has sunk in by far less than a millimetre, so this
    point is on the box's surface where it met the stick."""
    s = np.linspace(0.0, 1.0, samples)[:, None]
    pts = np.asarray(a_m, float) + s * (np.asarray(b_m, float) - np.asarray(a_m, float))
    best: tuple[float, np.ndarray, str] | None = None
    for box in boxes:
        clamped = np.clip(pts, np.asarray(box.min_m), np.asarray(box.max_m))
        d = np.linalg.norm(pts - clamped, axis=1)
        i = int(np.argmin(d))
        if best is None or d[i] < best[0]:
            best = (float(d[i]), clamped[i], box.name)
    if best is None:
        return None
    p = best[1]
    return (float(p[0]), float(p[1]), float(p[2])), best[2]


def dome_force(R_base_tool: np.ndarray, force_base_n: np.ndarray) -> np.ndarray:
    """What the sensor dome reads (sensor frame, z axial) for a force applied to the stick."""
    return LEVER @ (R_base_tool.T @ force_base_n)


def weight_base_n(mass_kg: float) -> np.ndarray:
    return np.array([0.0, 0.0, -mass_kg * GRAVITY_MPS2])
