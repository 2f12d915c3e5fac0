"""What a turn of the tool costs: the time the slowest joint needs between two configurations at
the joints' speed limits.

A reorientation is one joint move (:mod:`hapex.runtime.motion.joints`) whose joints all run at
the same share of their limits, so this ranks turns as their durations do. The angle between
the stick's axes does not: two directions 20 degrees apart can lie on arm configurations half a
turn of the base apart (the benchmark world's level directions, yaw 0 and 20 degrees: joint 1 at
100 and at 260 degrees across the near face), and such a turn takes about 10 s against 1-3 s.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from hapex.core.grid import Index
from hapex.core.reach import ReachMap


def turn_s(model: object, q_from: np.ndarray, q_to: np.ndarray, speed_rad_s: np.ndarray) -> float:
    """Seconds the slowest joint takes from ``q_from`` to ``q_to`` at ``speed_rad_s``
    (continuous joints the short way round, as a joint move goes)."""
    delta = model.joint_delta(q_from, q_to)  # type: ignore[attr-defined]
    return float(np.max(np.abs(delta) / np.asarray(speed_rad_s, dtype=float)))


def cheapest_turn(
    model: object,
    q_from: np.ndarray,
    reach: ReachMap,
    cells: Iterable[Index],
    speed_rad_s: np.ndarray,
) -> tuple[float, Index] | None:
    """The cheapest turn from ``q_from`` to the reach table's configuration at one of ``cells``:
    (its :func:`turn_s`, the cell), the first cell in the order given on a tie; None when the
    table reaches none of them."""
    best: tuple[float, Index] | None = None
    for cell in cells:
        q = reach.q_of(cell)
        if q is None:
            continue
        t = round(turn_s(model, q_from, q, speed_rad_s), 3)
        if best is None or t < best[0]:
            best = (t, cell)
    return best
