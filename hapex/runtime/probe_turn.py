"""Turning the tool between two stick directions of ``hapex probe`` in the free space in front
of the grid, the tip held at one point while the stick axis turns.

A single joint move from a pose at one direction to the reach table's pose at another swings
the stick where neither pose puts it: on the 6x6x4 grid, from 30 degrees down and 30 left to
35 down and 60 right, through the robot's body below the grid (BENCHMARKS.md 6b), so that
direction was never used. Here the axis turns in steps of at most ``STEP_DEG`` with the tip
held at the turn point, each step's inverse kinematics seeded from the last (the way the reach
tables' branches were seeded, :func:`hapex.runtime.direction_setup.direction_seed`); the joint
path is made of the fewest straight joint moves between those poses that pass the whole-path
check (arm, tool and stick against everything not known free and the robot's body). Several
turn points are tried: in front of the near face's middle, then higher in front of it (further
from the body below).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hapex.core.approach import check_joint_path
from hapex.core.grid import GridSpec
from hapex.core.kinematics import ArmModel
from hapex.core.stick_task import axis_error, rotation_exp
from hapex.runtime.motion import MoveKind

STEP_DEG = 6.0  # the largest turn of the stick axis between two solved poses
MIN_STEP_DEG = 0.75  # the finest step tried where a step fails
MAX_JOINT_STEP_RAD = 0.5  # a larger jump between two poses is a branch flip: no turn there


def turn_poses(
    model: ArmModel, p_m: np.ndarray, q_rad: np.ndarray, to: ArmModel
) -> list[np.ndarray] | None:
    """The poses of a turn from the stick axis at ``q_rad`` onto ``to``'s, the tip held at
    ``p_m`` (the last one with ``to``'s stick axis); None when a step has no
    solution or flips a joint even at the finest step (a step is halved down to
    ``MIN_STEP_DEG`` where it fails: near the straight wrist the joints turn fast)."""
    R0 = model.fk_tip(q_rad)[:3, :3]
    e = axis_error(R0[:, 2], to.exploring_rotation()[:, 2])
    total_deg = float(np.degrees(np.linalg.norm(e)))
    q = np.asarray(q_rad, float)
    out: list[np.ndarray] = []
    s, step = 0.0, min(1.0, STEP_DEG / max(total_deg, 1e-9))
    while s < 1.0 - 1e-12:
        s1 = min(1.0, s + step)
        # The axis turned; the roll about it is left to the IK (the stick task is five-
        # dimensional: forcing the exploring rotation's roll at the end turned the wrist 1 rad).
        R = rotation_exp(e * s1) @ R0
        r = to.ik_tip(np.asarray(p_m, float), q, rotation=R)
        jump = float(np.max(np.abs(to.joint_delta(q, r.q)))) if r.converged else np.inf
        if jump > MAX_JOINT_STEP_RAD:
            if step * total_deg <= MIN_STEP_DEG:
                return None
            step /= 2.0
            continue
        q, s = r.q, s1
        out.append(q)
        step = min(1.0, STEP_DEG / max(total_deg, 1e-9))
    return out


def tip_enters(
    model: ArmModel,
    q_from: np.ndarray,
    q_to: np.ndarray,
    box_m: tuple[np.ndarray, np.ndarray],
    radius_m: float,
    step_rad: float = 0.02,
) -> np.ndarray | None:
    """The first tip position on the straight joint path from ``q_from`` to ``q_to`` (sampled
    as :func:`check_joint_path` samples it) whose sphere of ``radius_m`` reaches into the box
    ``box_m`` (``(min, max)``), or None when the tip stays out of it the whole way."""
    lo, hi = (np.asarray(v, float) for v in box_m)
    q0 = np.asarray(q_from, float)
    delta = model.joint_delta(q0, np.asarray(q_to, float))
    n = max(1, int(np.ceil(float(np.max(np.abs(delta))) / step_rad)))
    for i in range(1, n + 1):
        tip = np.asarray(model.fk_tip(q0 + (i / n) * delta)[:3, 3])
        if float(np.linalg.norm(tip - np.clip(tip, lo, hi))) < radius_m:
            return tip
    return None


def joint_legs(
    model: ArmModel,
    scene: object,
    q_from: np.ndarray,
    poses: Sequence[np.ndarray],
    keep_out: tuple[tuple[np.ndarray, np.ndarray], float] | None = None,
) -> tuple[list[np.ndarray], str]:
    """The fewest straight joint moves through ``poses`` (each from the last reached to the
    farthest pose whose whole path passes :func:`check_joint_path`, and with ``keep_out``
    (a box and a radius: the grid and the tip's) whose tip stays out of that box); empty and
    why when a step between two neighbouring poses does not pass.

    Why the tip stays out of the grid: merged into one straight joint move, poses of a turn
    in place swung the tip up to 12 cm into cells known free (box family seed 7), where a box
    filling a sliver of one met the stick; the turn is made where nothing but the robot's own
    space is, in front of or over the grid."""
    legs: list[np.ndarray] = []
    q = np.asarray(q_from, float)
    i = 0
    while i < len(poses):
        for j in range(len(poses) - 1, i - 1, -1):
            chk = check_joint_path(model, scene, q, poses[j])  # type: ignore[arg-type]
            inside = None
            if chk.ok and keep_out is not None:
                inside = tip_enters(model, q, poses[j], keep_out[0], keep_out[1])
            if chk.ok and inside is None:
                legs.append(poses[j])
                q = poses[j]
                i = j + 1
                break
            if j == i:
                if inside is not None:
                    return [], f"the turn's tip would enter the grid at {np.round(inside, 3)} m"
                return [], chk.detail
    return legs, ""


def _grid_box(grid: GridSpec) -> tuple[np.ndarray, np.ndarray]:
    """The grid's box in the base frame (``(min, max)``)."""
    lo = np.asarray(grid.origin_m, float)
    w, h, d = grid.shape
    s = grid.cell_size_m
    return lo, lo + np.array([d * s, w * s, h * s])


async def turn_in_place(prober: object, to: ArmModel) -> bool:
    """Turn the rig's tool onto ``to``'s direction with the tip out of the grid (``prober``:
    the :class:`~hapex.runtime.prober.Prober` of the current direction, its tip outside the
    grid); False (the rig at its old direction, the tip at a turn point) when no turn point
    gives a checked path or a move of the turn is stopped (it goes back the way it came).
    Refusals go to the prober's result."""
    from hapex.runtime.passes import use_orientation
    from hapex.runtime.prober_base import ProberBase

    assert isinstance(prober, ProberBase)
    rig = prober.rig
    ex = rig.executor
    cells = sorted(prober.entry_cells(), key=prober._from_center)
    mid = cells[0] if cells else None
    if mid is None:
        return False
    top = prober.grid.shape[1] - 1
    # The middle of the near face, then its top row (further from the robot's body), then
    # over the grid's front top edge.
    points: list[tuple[object, np.ndarray]] = [(mid, np.asarray(prober.front_point(mid)))]
    upper = (mid[0], top, 0)
    if upper in prober.in_reach and upper != mid:
        points.append((upper, np.asarray(prober.front_point(upper))))
    if upper in prober.in_reach:
        lift = np.array([0.0, 0.0, prober.grid.cell_size_m])
        points.append((upper, np.asarray(prober.front_point(upper)) + lift))
    why = "no turn point"
    for cell, p in points:
        if float(np.linalg.norm(ex.tip_m() - p)) > 0.002:
            if not await prober._go_to_front(cell):  # type: ignore[arg-type]
                continue
            if float(np.linalg.norm(ex.tip_m() - p)) > 0.002:
                chk = prober._precheck(p, frozenset())
                if not chk.ok:
                    why = chk.detail
                    continue
                out = await prober._line(p, prober.transit_speed_mps, MoveKind.TRANSIT)
                prober._check_abort(out)
                if not out.reached:
                    continue
        q_now = ex.measured_q()
        poses = turn_poses(rig.model, p, q_now, to)
        if poses is None:
            why = f"no stepwise turn at {np.round(p, 3)}"
            continue
        # Every turn point is outside the grid: the tip stays out of it while the tool turns.
        keep_out = (_grid_box(prober.grid), prober.tip_radius_m)
        legs, why = joint_legs(to, rig.scene, q_now, poses, keep_out)
        if not legs:
            continue
        prober.status.phase = "turning the tool"
        old = rig.model
        use_orientation(rig, to)
        done = [q_now]
        for q in legs:
            prober._reset_latch()
            out = await prober._joint_move(q)
            prober._check_abort(out)
            if not out.reached:
                # Stopped part-way (the executor's own check one step ahead, which the
                # planned path did not foresee): back through the poses it came by, at the
                # old direction, and the caller turns the old way.
                why = out.stop.detail if out.stop is not None else "not reached"
                prober.result.refusals.append(f"turn of the tool stopped: {why}")
                for q_back in reversed(done):
                    prober._reset_latch()
                    back = await prober._joint_move(q_back)
                    prober._check_abort(back)
                use_orientation(rig, old)
                prober._reset_latch()
                return False
            done.append(q)
        prober._reset_latch()
        return True
    prober.result.refusals.append(f"turn of the tool in front of the grid: {why}")
    return False
