"""Can the stick go in a straight line from here to there? Checked before the arm moves.

The finite set of targets (cell centres) and straight moves between them make a deterministic
roadmap: a line is followed kinematically in small steps (IK seeded from the previous step, so
the joints follow the same branch the Jacobian loop will follow), and each step is checked for
reach, joint continuity, singularity and collisions against the scene with the given cells open
to the stick. A refused line always carries a reason. No random sampling.
"""

from __future__ import annotations

import math
from collections.abc import Collection
from dataclasses import dataclass, replace
from enum import Enum
from typing import Any

import numpy as np

from hapex.core.collision import CollisionScene
from hapex.core.grid import GridSpec, Index

# Every check made before the arm moves keeps this far (every capsule, the stick included,
# inflated by it) from the robot body and every cell not known free; the control loop's own
# check, one step ahead while the arm moves, keeps none. The arm ends a move anywhere within
# the executor's end tolerance (1 mm at the tip) of its target, with the stick's axis up to
# about 0.07 degrees off (0.5 mm at the sensor, 0.45 m behind the tip). A line planned with
# less left than that was refused or allowed by where within that millimetre the last move
# had ended (the stick 0.65 mm from an occupied cell on the benchmark world), and a move could
# end with a part in a cell it was not cleared for (the tool sensor's capsule tangent to the
# floor object's top at the end of a transit, then 0.5 mm inside it): BENCHMARKS 3a, fifth
# session.
PLAN_CLEARANCE_M = 0.0015


def inflated(capsules: list[Any], clearance_m: float) -> list[Any]:
    """``capsules`` with each radius grown by ``clearance_m`` (the same list for 0)."""
    if clearance_m == 0.0:
        return capsules
    return [
        c
        if getattr(c.part, "value", None) == "stick"
        else replace(c, radius_m=float(c.radius_m) + clearance_m)
        for c in capsules
    ]


def planned_capsules(model: Any, q: np.ndarray, clearance_m: float = PLAN_CLEARANCE_M) -> list[Any]:
    """The collision capsules of ``q`` as every check before a move sees them."""
    return inflated(list(model.collision_capsules(q)), clearance_m)


class Refusal(str, Enum):
    """Why a cell or a move was refused."""

    OUT_OF_REACH = "out_of_reach"  # no arm configuration puts the tip there at the tool pose
    NO_COLLISION_FREE_CONFIGURATION = "no_collision_free_configuration"
    NO_FREE_APPROACH = "no_free_approach"  # enclosed by space that cannot be entered safely
    SINGULARITY = "singularity"


@dataclass(frozen=True)
class LineCheck:
    ok: bool
    q_end: np.ndarray | None
    reason: Refusal | None = None
    detail: str = ""
    fraction: float = 1.0  # how far along the line the check got
    # The grid cells a refused line collided with (empty for a refusal the scene has no part
    # in: reach, joint jumps, singularity, the robot body). The same line from the same start
    # is refused again while every one of them is still an obstacle.
    blocking: frozenset[Index] = frozenset()


def planned_start(
    model: Any, grid: GridSpec, q: np.ndarray, tolerance_m: float = 0.002
) -> np.ndarray:
    """``q`` moved onto the grid point its tip rests at, for checking a move from there as it
    was planned: every move the explorer plans starts and ends on the lattice of cell centres
    (inside the grid or, like the points in front of it, outside), and the arm ends a move
    anywhere within its end tolerance of the target. When the tip is within ``tolerance_m`` of
    the nearest lattice point: IK there seeded with ``q`` (the same branch, the stick's
    direction exact); else (or without a converged IK) ``q`` itself."""
    tip = np.asarray(model.fk_tip(q)[:3, 3], dtype=float)
    s = grid.cell_size_m
    o = np.asarray(grid.origin_m, dtype=float)
    p = o + (np.floor((tip - o) / s) + 0.5) * s
    if float(np.linalg.norm(p - tip)) > tolerance_m:
        return np.asarray(q, dtype=float)
    ik = model.ik_tip(p, q)
    return np.asarray(ik.q, dtype=float) if ik.converged else np.asarray(q, dtype=float)


def check_line(
    model: Any,
    scene: CollisionScene | None,
    q_start: np.ndarray,
    p_to: np.ndarray,
    open_cells: Collection[Index] = (),
    step_m: float = 0.005,
    max_joint_step_rad: float = 0.15,
    sigma_min: float = 0.02,
    clearance_m: float = PLAN_CLEARANCE_M,
) -> LineCheck:
    """Follow the tip from where ``q_start`` puts it to ``p_to`` and check every step, each
    capsule ``clearance_m`` clear of everything not open to it. The same question asked again
    gets the answer the scene's memo holds while it is sure to be the same
    (:mod:`hapex.core.answer_memo`), its joints a copy."""
    memo = scene.answers if scene is not None else None
    if memo is None:
        return _check_line(
            model, scene, q_start, p_to, open_cells, step_m, max_joint_step_rad, sigma_min,
            clearance_m,
        )  # fmt: skip
    q0, p1 = np.asarray(q_start, dtype=float), np.asarray(p_to, dtype=float)
    key = (
        "line", q0.shape, q0.tobytes(), p1.shape, p1.tobytes(), frozenset(open_cells), step_m,
        max_joint_step_rad, sigma_min, clearance_m,
    )  # fmt: skip
    got = memo.get(model, key)
    if got is None:
        got = _check_line(
            model, scene, q0, p1, open_cells, step_m, max_joint_step_rad, sigma_min, clearance_m
        )
        # Only a collision's refusal can change when a cell is made free.
        memo.put(model, key, got, got.reason is not Refusal.NO_COLLISION_FREE_CONFIGURATION)
    return got if got.q_end is None else replace(got, q_end=got.q_end.copy())


def _check_line(
    model: Any,
    scene: CollisionScene | None,
    q_start: np.ndarray,
    p_to: np.ndarray,
    open_cells: Collection[Index],
    step_m: float,
    max_joint_step_rad: float,
    sigma_min: float,
    clearance_m: float,
) -> LineCheck:
    p_from = np.asarray(model.fk_tip(q_start)[:3, 3], dtype=float)
    p_to = np.asarray(p_to, dtype=float)
    dist = float(np.linalg.norm(p_to - p_from))
    n = max(1, math.ceil(dist / step_m))
    q = np.asarray(q_start, dtype=float)
    for i in range(1, n + 1):
        s = i / n
        p = p_from + s * (p_to - p_from)
        ik = model.ik_tip(p, q)
        if not ik.converged:
            return LineCheck(
                False, None, Refusal.OUT_OF_REACH, f"no IK at {_fmt(p)}: {ik.reason.value}", s
            )
        jump = float(np.max(np.abs(model.joint_delta(q, ik.q))))
        if jump > max_joint_step_rad:
            return LineCheck(
                False,
                None,
                Refusal.SINGULARITY,
                f"joints jump {math.degrees(jump):.0f} deg near {_fmt(p)}",
                s,
            )
        sv = float(np.linalg.svd(model.tip_jacobian(ik.q), compute_uv=False)[-1])
        if sv < sigma_min:
            return LineCheck(
                False, None, Refusal.SINGULARITY, f"near a singularity at {_fmt(p)}", s
            )
        if scene is not None:
            report = scene.check_open(planned_capsules(model, ik.q, clearance_m), open_cells)
            if report.collides:
                cells = frozenset(h.obstacle for h in report.hits if isinstance(h.obstacle, tuple))
                return LineCheck(
                    False,
                    None,
                    Refusal.NO_COLLISION_FREE_CONFIGURATION,
                    f"at {_fmt(p)}: {report.describe()}",
                    s,
                    cells,
                )
        q = ik.q
    return LineCheck(True, q)


def check_joint_path(
    model: Any,
    scene: CollisionScene | None,
    q_from: np.ndarray,
    q_to: np.ndarray,
    step_rad: float = 0.02,
    clearance_m: float = PLAN_CLEARANCE_M,
) -> LineCheck:
    """Check a joint move (a reorientation) the whole way: the straight joint-space path from
    ``q_from`` to ``q_to`` (continuous joints the short way), sampled every ``step_rad`` of the
    largest joint, against the scene with nothing open (arm, tool and stick all in known-free
    space or outside the grid, ``clearance_m`` clear of the rest). Asked again, the answer the
    scene's memo holds while it is sure to be the same (:mod:`hapex.core.answer_memo`)."""
    q0, q1 = np.asarray(q_from, dtype=float), np.asarray(q_to, dtype=float)
    if scene is None:
        return _check_joint_path(model, scene, q0, q1, step_rad, clearance_m)
    key = ("joints", q0.shape, q0.tobytes(), q1.shape, q1.tobytes(), step_rad, clearance_m)
    got = scene.answers.get(model, key)
    if got is None:
        got = _check_joint_path(model, scene, q0, q1, step_rad, clearance_m)
        scene.answers.put(model, key, got, got.ok)  # only a collision refuses a joint path
    return got if got.q_end is None else replace(got, q_end=got.q_end.copy())


def _check_joint_path(
    model: Any,
    scene: CollisionScene | None,
    q0: np.ndarray,
    q_to: np.ndarray,
    step_rad: float,
    clearance_m: float,
) -> LineCheck:
    delta = model.joint_delta(q0, q_to)
    n = max(1, math.ceil(float(np.max(np.abs(delta))) / step_rad))
    for i in range(1, n + 1):
        s = i / n
        q = q0 + s * delta
        if scene is not None:
            report = scene.check_open(planned_capsules(model, q, clearance_m), ())
            if report.collides:
                tip = model.fk_tip(q)[:3, 3]
                return LineCheck(
                    False,
                    None,
                    Refusal.NO_COLLISION_FREE_CONFIGURATION,
                    f"joint move at {_fmt(tip)}: {report.describe()}",
                    s,
                )
    return LineCheck(True, q0 + delta)


def _fmt(p: np.ndarray) -> str:
    return "(" + ", ".join(f"{v:.3f}" for v in p) + ") m"
