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
from hapex.core.kinematics import ArmModel
from hapex.core.stick_task import axis_error, rotation_exp
from hapex.runtime.motion import MoveKind, move_joints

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


def joint_legs(
    model: ArmModel, scene: object, q_from: np.ndarray, poses: Sequence[np.ndarray]
) -> tuple[list[np.ndarray], str]:
    """The fewest straight joint moves through ``poses`` (each from the last reached to the
    farthest pose whose whole path passes :func:`check_joint_path`); empty and why when a
    step between two neighbouring poses does not pass."""
    legs: list[np.ndarray] = []
    q = np.asarray(q_from, float)
    i = 0
    while i < len(poses):
        for j in range(len(poses) - 1, i - 1, -1):
            chk = check_joint_path(model, scene, q, poses[j])  # type: ignore[arg-type]
            if chk.ok:
                legs.append(poses[j])
                q = poses[j]
                i = j + 1
                break
            if j == i:
                return [], chk.detail
    return legs, ""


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
        legs, why = joint_legs(to, rig.scene, q_now, poses)
        if not legs:
            continue
        prober.status.phase = "turning the tool"
        old = rig.model
        use_orientation(rig, to)
        done = [q_now]
        for q in legs:
            prober._reset_latch()
            out = await move_joints(ex, q)
            prober._check_abort(out)
            if not out.reached:
                # Stopped part-way (the executor's own check one step ahead, which the
                # planned path did not foresee): back through the poses it came by, at the
                # old direction, and the caller turns the old way.
                why = out.stop.detail if out.stop is not None else "not reached"
                prober.result.refusals.append(f"turn of the tool stopped: {why}")
                for q_back in reversed(done):
                    prober._reset_latch()
                    back = await move_joints(ex, q_back)
                    prober._check_abort(back)
                use_orientation(rig, old)
                prober._reset_latch()
                return False
            done.append(q)
        prober._reset_latch()
        return True
    prober.result.refusals.append(f"turn of the tool in front of the grid: {why}")
    return False
