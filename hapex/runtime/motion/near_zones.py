"""A transit's slow stretches: where its stick passes near space not known free.

The explorer names the boxes of the cells not known free near the line (a :class:`NearSpace`);
along the stretches where the stick's swept capsule comes within ``within_m`` of one of them
(:func:`hapex.core.swept_clearance.near_intervals_m`) the reference is capped at the speed a
probe enters an unknown cell: ``speed_mps`` (the probe speed), lowered further where the arm's
stopping distance would exceed the overtravel budget (as :mod:`speed_profile` does for a
probe's boundary). A sliver of an obstacle met there stops the arm within about a probe's
travel instead of a transit's.

Computed once per plan (the move's start, and a re-plan after a late step), at rest.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hapex.core.boundary import speed_within_stop_m
from hapex.core.reference import SlowZones
from hapex.core.swept_clearance import near_intervals_m
from hapex.runtime.motion.speed_profile import stick_from_tip

if TYPE_CHECKING:
    from hapex.runtime.motion.executor import MotionExecutor

_REFERENCE_SHARE = 0.98  # as a probe's: the position correction may add about 2 %


@dataclass(frozen=True)
class NearSpace:
    """Boxes (K x 3 lower and upper corners, base frame) of space not known free, the distance
    from them within which the stick slows, and the speed it slows to."""

    lo_m: np.ndarray
    hi_m: np.ndarray
    within_m: float
    speed_mps: float


def near_zones(
    ex: MotionExecutor, q: np.ndarray, start_m: np.ndarray, target_m: np.ndarray, near: NearSpace
) -> SlowZones | None:
    """The slow zones of a line from ``start_m`` to ``target_m`` with the arm at ``q``, or None
    when the stick stays ``near.within_m`` or further from every box the whole way."""
    a_rel, b_rel, radius = stick_from_tip(ex, q)
    intervals = near_intervals_m(
        start_m, target_m, a_rel, b_rel, radius, near.lo_m, near.hi_m, near.within_m
    )
    if not intervals:
        return None
    delta = np.asarray(target_m, float) - np.asarray(start_m, float)
    u = delta / max(float(np.linalg.norm(delta)), 1e-12)
    speed = speed_within_stop_m(
        ex.model.tip_jacobian(q),  # type: ignore[attr-defined]
        u,
        ex.stop_budget_m,
        ex.braking_accel_rad_s2(),
        ex.stop_delay_s,
        near.speed_mps,
        proportional=ex.contact_brake_proportional,
    )
    margin = ex.boundary_margin_m
    zones = tuple((max(0.0, s0 - margin), s1) for s0, s1 in intervals)
    return SlowZones(_REFERENCE_SHARE * speed, zones)


def merged(a: SlowZones | None, b: SlowZones | None) -> SlowZones | None:
    """Both sets of slow stretches at the lower of their caps (a probe's boundary zone and its
    near zones are capped at the same stop-budget speed: the same direction, the same probe
    speed)."""
    if a is None or b is None:
        return a if b is None else b
    return SlowZones(min(a.speed_mps, b.speed_mps), a.intervals_m + b.intervals_m)
