"""Which way a force on the stick pushes, from what the dome reads.

The stick is a lever on the OptoForce dome: a lateral push on the stick reads at the dome as a
lateral force in the opposite direction, while an axial push passes straight through (thesis
section 2.5.2). :data:`LEVER` (tool frame, z along the stick) maps one to the other both ways
(it is its own inverse); the simulated rig's contact model reads through it too
(:mod:`hapex.sim.contact`). Pure.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

LEVER = np.diag([-1.0, -1.0, 1.0])


def lateral_push_base(
    R_base_sensor: np.ndarray, reading_n: Sequence[float], min_n: float = 1e-6
) -> np.ndarray | None:
    """The unit vector (base frame) of the push the world gives the stick across its axis, from
    a compensated reading (sensor frame, N); None when the reading has no lateral part. Moving
    the stick that way takes it off what it presses on."""
    R = np.asarray(R_base_sensor, dtype=float)
    f = np.asarray(reading_n, dtype=float)
    push = R @ (LEVER @ np.array([f[0], f[1], 0.0]))
    n = float(np.linalg.norm(push))
    return push / n if n > min_n else None


def push_base(
    R_base_sensor: np.ndarray, reading_n: Sequence[float] | np.ndarray, min_n: float = 1e-6
) -> np.ndarray | None:
    """The unit vector (base frame) of the whole push the world gives the stick, its lateral
    part read through the lever and its axial part as read; None when the reading is zero. A
    step against it presses the stick further into what it rests on."""
    R = np.asarray(R_base_sensor, dtype=float)
    push = R @ (LEVER @ np.asarray(reading_n, dtype=float)[:3])
    n = float(np.linalg.norm(push))
    return push / n if n > min_n else None
