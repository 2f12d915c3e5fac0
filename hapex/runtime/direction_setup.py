"""The candidate directions of a profile, each with its model and reach table, computed before
the arm moves (never in the control loop)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from hapex.config import Profile
from hapex.core.directions import angle_deg
from hapex.core.grid import GridSpec
from hapex.core.kinematics import ArmModel
from hapex.core.probe_options import ProbeRule, tool_rule
from hapex.core.reach import ReachMap, compute_reach
from hapex.core.stick_task import axis_error, rotation_exp
from hapex.runtime.passes import Pass


def probe_rule(profile: Profile) -> ProbeRule:
    return tool_rule(profile.tool, profile.grid.above_known_free)


def _turn(
    model_k: ArmModel, p: np.ndarray, q: np.ndarray, R0: np.ndarray, R1: np.ndarray
) -> np.ndarray | None:
    """Turn the stick axis from ``R0``'s to ``R1``'s in steps of at most 6 degrees with the tip
    held at ``p``, each IK seeded from the last; None if a step fails or flips a joint."""
    e = axis_error(R0[:, 2], R1[:, 2])
    n = max(1, int(np.ceil(np.degrees(float(np.linalg.norm(e))) / 6.0)))
    for i in range(1, n + 1):
        R = rotation_exp(e * i / n) @ R0 if i < n else R1
        r = model_k.ik_tip(p, q, rotation=R)
        if not r.converged or float(np.max(np.abs(model_k.joint_delta(q, r.q)))) > 0.5:
            return None
        q = r.q
    return q


def direction_seed(
    model_k: ArmModel,
    first: ArmModel,
    grid: GridSpec,
    q_ready: np.ndarray,
    done: list[Pass] | None = None,
) -> np.ndarray | None:
    """A configuration on a good IK branch for direction ``model_k``: the stick axis turned in
    small steps, the tip held on a cell, from the solution of a direction already solved
    (``done``, nearest direction first; the first direction's solution from the ready pose at
    the grid's centre otherwise), the way the arm turns. Several cells are tried (the
    straight-wrist singularity lies between some directions at some cells); failing all, the
    grid's centre solved straight from the ready pose."""
    w, h, d = grid.shape
    centre = (w // 2, h // 2, d // 2)
    R1 = model_k.exploring_rotation()
    cells = [
        centre,
        (w // 4, h // 2, d // 3),
        (3 * w // 4, h // 2, d // 3),
        (w // 2, h - 1, 0),
        # Near and low: where a steep stick (from above) still reaches.
        (w // 2, 0, 0),
        (w // 2, h // 4, 0),
    ]
    anchors: list[tuple[ArmModel, ReachMap | None]] = [(p.model, p.reach) for p in done or []]
    if not anchors:
        anchors = [(first, None)]
    anchors.sort(key=lambda a: angle_deg(a[0].exploring_rotation()[:, 2], R1[:, 2]))
    for anchor, table in anchors:
        for cell in cells:
            pt = np.asarray(grid.center_m(cell))
            if table is not None:
                q0 = table.q_of(cell)
            else:
                ik = anchor.ik_tip(pt, q_ready)
                q0 = ik.q if ik.converged else None
            if q0 is None:
                continue
            q = _turn(model_k, pt, q0, anchor.exploring_rotation(), R1)
            if q is not None:
                return q
    r = model_k.ik_tip(np.asarray(grid.center_m(centre)), q_ready)
    return r.q if r.converged else None


def direction_passes(
    profile: Profile, grid: GridSpec, model: ArmModel | None = None, reach: ReachMap | None = None
) -> list[Pass]:
    """The profile's orientation first, then every ``[tool] extra_orientations_deg`` the arm
    reaches at least one cell of the grid at (each seeded from the directions before it)."""
    first = model or ArmModel.from_profile(profile)
    q_ready = np.asarray(profile.ready_rad)
    passes = [Pass(first, reach or compute_reach(first, grid, q_ready))]
    for pitch_deg, yaw_deg, roll_deg in profile.tool.extra_orientations_deg:
        tool = profile.tool.at_orientation(pitch_deg, yaw_deg, roll_deg)
        model_k = ArmModel.from_profile(replace(profile, tool=tool))
        seed_q = direction_seed(model_k, first, grid, q_ready, passes)
        if seed_q is None:
            continue
        table = compute_reach(model_k, grid, seed_q)
        if table.in_reach_count:
            passes.append(Pass(model_k, table))
    return passes
