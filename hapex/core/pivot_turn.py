"""A turn of the tool between two stick directions with its tip held at one point: the stick
pivots about its tip.

A turn inside the grid (:func:`hapex.core.passable.plan_inside_turn`) is a joint move between
the two directions' reach-table poses at one cell. The straight joint path between them keeps
neither the tip nor the stick where they were: between stick directions 30 degrees or more
apart it swings the tip centimetres off the cell's centre and the stick through the cells
beside it (table family seed 7: from (15, 30) to (-15, 30) at (3, 0, 2), the tip 4 cm off and
the stick into a cell not known free), so the turn is refused while one that holds the tip
still, the stick's axis turned a part at a time, passes: the stick then sweeps little more
than the fan between its two lines (every leg is checked the whole way).

:func:`pivot_legs` finds such a turn: the turn of the stick's axis from the one pose's to the
other's split into ``n`` equal parts (across the stick, the shortest way; the roll is the
stick task's, :mod:`hapex.core.stick_task`, as in the turns of
:func:`hapex.runtime.direction_setup.direction_seed`), the inverse kinematics with the tip at
the point for each part (seeded with the last), and every leg between two of them a joint move
checked the whole way (:func:`hapex.core.approach.check_joint_path`); the fewest legs that
pass. Pure and synchronous.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from hapex.core.approach import check_joint_path
from hapex.core.collision import CollisionScene
from hapex.core.stick_task import axis_error, rotation_exp

#: How many legs a pivot turn may be split into, fewest first (one is the straight joint path).
LEG_COUNTS = (2, 4, 8)


def pivot_legs(
    model: Any,
    scene: CollisionScene | None,
    q_from: np.ndarray,
    q_to: np.ndarray,
    point_m: Sequence[float] | np.ndarray,
    counts: Sequence[int] = LEG_COUNTS,
) -> tuple[np.ndarray, ...] | None:
    """The poses a turn from ``q_from`` to ``q_to`` (both with the tip at ``point_m``) goes
    through with the tip held there, ``q_to`` last: the fewest legs of ``counts`` whose every
    pose converges and whose every leg is a clear joint path; None when no count gives one."""
    q0 = np.asarray(q_from, dtype=float)
    q1 = np.asarray(q_to, dtype=float)
    p = np.asarray(point_m, dtype=float)
    R0 = np.asarray(model.fk_tip(q0)[:3, :3], dtype=float)
    R1 = np.asarray(model.fk_tip(q1)[:3, :3], dtype=float)
    w = axis_error(R0[:, 2], R1[:, 2])  # the roll is free (the stick task's)
    for n in counts:
        legs: list[np.ndarray] = []
        q = q0
        for i in range(1, n):
            ik = model.ik_tip(p, q, rotation=rotation_exp(w * (i / n)) @ R0)
            if not ik.converged or not check_joint_path(model, scene, q, ik.q).ok:
                break
            q = np.asarray(ik.q, dtype=float)
            legs.append(q)
        else:
            if check_joint_path(model, scene, q, q1).ok:
                return (*legs, q1)
    return None
