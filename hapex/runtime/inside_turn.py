"""Turning the tool inside the grid, for a probe whose launch cell is an island at its direction:
in at another direction, through cells passable there, and the tool turned at a cell from which
the launch is passable at the probe's direction (:func:`hapex.core.passable.plan_inside_turn`).

The turn is a joint move checked the whole way against everything not known free before the
arm moves (and one step ahead while it moves), as every reorientation is.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from hapex.core.approach import check_joint_path
from hapex.core.grid import CellState, Index
from hapex.core.passable import TurnTimes, plan_inside_turn
from hapex.core.planners.base import Step
from hapex.core.probe_options import DirectionTable
from hapex.runtime.explorer import Explorer, ExploreResult
from hapex.runtime.motion.joints import JOINT_SPEED_SHARE
from hapex.runtime.probe_left import enter_free_turning


async def turn_inside_towards(
    explorer: Explorer,
    tables: Sequence[DirectionTable],
    k: int,
    launch: Index,
    orient: Callable[[int], None],
    make_explorer: Callable[[int], Explorer],
) -> tuple[bool, ExploreResult | None]:
    """Bring the tip, at direction ``k`` (``explorer``'s), into a cell from which ``launch`` is
    passable at ``k``, by a turn inside the grid. ``orient(j)`` makes direction ``j`` the rig's;
    ``make_explorer(j)`` builds an explorer at ``j`` on the shared map. Returns (whether the tip
    is there at ``k``, the travelling explorer's result to merge)."""
    rig = explorer.rig
    free = frozenset(explorer.map.cells(CellState.FREE))
    times = turn_times(explorer, with_entry=explorer.current is None)
    plan = plan_inside_turn(explorer.grid, free, tables, k, launch, rig.scene, times)
    if plan is None:
        return False, None
    if explorer.current is not None and not await explorer.leave_grid():
        return False, None
    orient(plan.via)
    via = make_explorer(plan.via)
    turned = await enter_free_turning(via, [plan.face_path[0]])
    turned = turned and await _travel(via, plan.face_path)
    turned = turned and await _turn(via, tables[k], plan.turn_at, plan.legs)
    if not turned and via.current is not None:
        await via.leave_grid()
    orient(k)
    explorer.current = plan.turn_at if turned else None
    return turned, via.result


async def leave_turning(
    explorer: Explorer,
    tables: Sequence[DirectionTable],
    k: int,
    orient: Callable[[int], None],
    make_explorer: Callable[[int], Explorer],
) -> tuple[bool, ExploreResult | None]:
    """Take the tip out of the grid when no path at direction ``k`` leads from its cell to the
    near face: to a cell where the tool turns to another direction, and out from there at that
    one. Returns (whether the tip is out, the explorer at the other direction's result)."""
    rig = explorer.rig
    if explorer.current is None:
        return True, None
    free = frozenset(explorer.map.cells(CellState.FREE))
    times = turn_times(explorer, with_entry=False)
    plan = plan_inside_turn(explorer.grid, free, tables, k, explorer.current, rig.scene, times)
    if plan is None:
        return False, None
    if not await _travel(explorer, plan.own_path):
        return False, None
    q_via = tables[plan.via].reach.q_of(plan.turn_at)
    assert q_via is not None
    back = (*reversed(plan.legs[:-1]), q_via)  # the same turn, the other way
    if not await _turn(explorer, tables[plan.via], plan.turn_at, back):
        return False, None
    orient(plan.via)
    via = make_explorer(plan.via)
    via.current = plan.turn_at
    out = await _travel(via, tuple(reversed(plan.face_path))) and await via.leave_grid()
    explorer.current = None if out else via.current
    return out, via.result


def turn_times(explorer: Explorer, with_entry: bool) -> TurnTimes:
    """What the turn's joint moves and cells cost (:class:`hapex.core.passable.TurnTimes`):
    the joint moves' share of the speed limits, a cell at transit speed, and (``with_entry``:
    the tip out in front of the grid, where the turn onto the entry starts) the arm's joints."""
    ex = explorer.rig.executor
    speed = np.asarray(ex.arm.limits.speed_rad_s, dtype=float) * JOINT_SPEED_SHARE
    cell_s = explorer.grid.cell_size_m / explorer.transit_speed_mps
    return TurnTimes(speed, cell_s, ex.measured_q() if with_entry else None)


async def _travel(ex: Explorer, path: tuple[Index, ...]) -> bool:
    """Along ``path`` (from the tip's cell) at ``ex``'s direction; False if refused."""
    if len(path) < 2:
        return True
    return await ex._transit_to(Step(path[-1], path))


async def _turn(
    ex: Explorer, to: DirectionTable, cell: Index, legs: Sequence[np.ndarray] = ()
) -> bool:
    """Turn the tool, its tip in ``cell``, to the reach-table pose of direction ``to`` there,
    through the poses ``legs`` (a pivot about the tip, :mod:`hapex.core.pivot_turn`; that
    pose last) when given; False (the arm back where it was when it could not finish) if
    refused or stopped."""
    rig = ex.rig
    q_to = to.reach.q_of(cell)
    assert q_to is not None
    q_start = rig.executor.measured_q()
    done: list[np.ndarray] = [q_start]
    for q_leg in legs or (q_to,):
        q_now = rig.executor.measured_q()
        chk = check_joint_path(rig.model, rig.scene, q_now, q_leg)
        if not chk.ok:
            ex.result.refusals.append(f"turn inside the grid at {cell}: {chk.detail}")
            await _legs_back(ex, done)
            return False
        ex._reset_latch()
        out = await ex._joint_move(q_leg)
        ex._check_abort(out)
        if not out.reached:
            why = f"{out.stop.reason.value} {out.stop.detail}" if out.stop else ""
            ex.result.refusals.append(f"turn inside the grid at {cell} stopped: {why}")
            if out.contact is None:
                # Back the way it came (a straight joint move back from where the step ahead
                # stopped it was stopped at once as well, and the tip was left part-way through
                # the turn, out of the cell the run took it to be in: seen overhang 4x3x4,
                # shelf d2-3).
                await ex._joint_back(out, q_now)
                await _legs_back(ex, done)
            return False
        done.append(np.asarray(q_leg, dtype=float))
    return True


async def _legs_back(ex: Explorer, done: list[np.ndarray]) -> None:
    """Back through the poses of a pivot's legs made (``done``, from where the turn began) to
    where it began: each leg's joint path, checked before it was made, the other way."""
    for q in reversed(done[:-1]):
        ex._reset_latch()
        out = await ex._joint_move(q)
        ex._check_abort(out)
        if not out.reached:
            return
