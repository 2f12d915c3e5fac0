"""A stick touch during a joint move: recorded, placed where one cell alone can hold it, backed
out the way the move came (explore and probe alike).

A joint move (to the pose in front of the grid, a turn of the tool, a turn inside the grid, a
re-seat) runs through space checked free the whole way, as a transit does; a box filling a
sliver of a cell held free can still meet the stick. Before this, the contact stopped the
move and nothing backed out: on the box family's seed 7 a turn of the tool in front of the
grid met the corner of a box 1.3 cm into a free cell, the stick stayed pressed on it at 7.5 N,
and every later joint move stopped on that force at once (BENCHMARKS.md 6b, seventh session).
Here (:func:`on_joint_touch`, called by the explorer's one joint move for every joint move that
ends on a contact):

1. the contact is recorded as every contact is (``contacts.csv``, the PLY's contact points,
   the prober's ``contact_points.csv`` with the kind ``joint``);
2. it is placed when it can be (:func:`hapex.core.joint_touch_place.place_joint_touch`: the
   space the stick entered after it last read free lies in one cell), and that cell, held
   free, becomes occupied as a correction, as a transit's touch does; otherwise it is not
   placed, and the refusals say why (the cells the touch could be in, or outside the grid);
3. the arm backs out through the poses of the path it came by to where the move started (the
   force watched as a retract's), the corrected cell open to the stick it is leaving, and on
   out of that cell into a free neighbour when it rests in it;
4. the move reports itself not reached: its caller tries another way.

What stays a stop (:class:`~hapex.runtime.explorer.ExploreAborted`): a force before the move
moved (nothing the motion met), a touch within :data:`~hapex.runtime.transit_touch.SAME_PLACE_M`
of an earlier placed touch (the placement was wrong), and a back-out that does not get back.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from hapex.core.control import StopReason
from hapex.core.joint_touch_place import Stick, place_joint_touch
from hapex.runtime.explorer.status import ExploreAborted
from hapex.runtime.motion import MoveOutcome, move_joints
from hapex.runtime.transit_touch import (
    SAME_PLACE_M,
    STATIONARY_M,
    correct,
    out_of_cell,
    record_touch,
)

if TYPE_CHECKING:
    from hapex.runtime.explorer.retract import RetractMixin

#: A pose counts as free when the stick read free from that step for this long after it (the
#: reading lags the pose: see hapex.core.joint_touch_place).
READ_LAG_S = 0.05
#: Joint-space sub-steps between two free poses one control step apart (the stick between them
#: swept that space too).
SUB_STEPS = 4


def stick_at(model: object, q: np.ndarray) -> Stick:
    """The stick's capsule at the joints ``q``."""
    caps = model.collision_capsules(q)  # type: ignore[attr-defined]
    s = next(c for c in caps if getattr(c.part, "value", "") == "stick")
    return Stick(np.asarray(s.a_m, float), np.asarray(s.b_m, float), float(s.radius_m))


def free_sticks(model: object, out: MoveOutcome, period_s: float) -> list[Stick]:
    """The stick at every pose of the joint move's path where it was free (see
    :data:`READ_LAG_S`), with sub-steps between consecutive ones."""
    path = out.joint_path
    lag = max(1, math.ceil(READ_LAG_S / max(period_s, 1e-6)))
    sticks: list[Stick] = []
    last: int | None = None
    for k in range(len(path) - lag):
        if not all(free for _q, free in path[k : k + lag + 1]):
            continue
        q = np.asarray(path[k][0], float)
        if last == k - 1:
            q_prev = np.asarray(path[last][0], float)
            for i in range(1, SUB_STEPS):
                sticks.append(stick_at(model, q_prev + (q - q_prev) * (i / SUB_STEPS)))
        sticks.append(stick_at(model, q))
        last = k
    return sticks


async def on_joint_touch(ex: RetractMixin, out: MoveOutcome, q_start: np.ndarray) -> str:
    """Handle a joint move that ended on a stick contact (see the module doc); returns what
    was done, in words (also among the refusals); raises :class:`ExploreAborted` for what
    stays a stop."""
    assert out.contact is not None
    ev = out.contact
    force = f"lateral {ev.lateral_n:.2f} N, axial {ev.axial_n:.2f} N"
    tip = out.contact_tip_m if out.contact_tip_m is not None else out.end_m
    at = tuple(round(float(v), 4) for v in tip)
    model = ex.rig.model
    if float(np.linalg.norm(np.asarray(tip) - np.asarray(out.start_m))) < STATIONARY_M:
        record_touch(ex, out, None, "joint")
        raise ExploreAborted(
            StopReason.CONTACT,
            f"force while stationary at {at} m (before the joint move moved): {force}",
        )
    q_contact = out.contact_q_rad if out.contact_q_rad is not None else ex.rig.executor.measured_q()
    place = place_joint_touch(
        ex.grid, stick_at(model, q_contact), free_sticks(model, out, ex.rig.executor.period_s)
    )
    cell = place.cell if place.cell is not None and ex.map.is_free(place.cell) else None
    record_touch(ex, out, cell, "joint")
    if cell is not None:
        earlier = [
            p for p in ex.transit_touches
            if float(np.linalg.norm(np.asarray(p) - np.asarray(tip))) < SAME_PLACE_M
        ]  # fmt: skip
        if earlier:
            await _back(ex, out, q_start, frozenset({cell}))
            raise ExploreAborted(
                StopReason.CONTACT,
                f"contact during a joint move at {at} m again, within "
                f"{SAME_PLACE_M * 1000:.0f} mm of an earlier placed touch at {earlier[0]} m: "
                f"the map cannot place what is touched ({force})",
            )
        ex.transit_touches.append(at)
        correct(
            ex,
            cell,
            f"the stick's {place.part} touched it during a joint move, tip at {at} m ({force})",
            "a joint move",
        )
        what = f"touch during a joint move, tip at {at} m: placed in {cell} ({place.detail})"
    else:
        why = place.detail if place.cell is None else f"{place.cell} is not free"
        what = f"touch during a joint move, tip at {at} m ({force}): not placed: {why}"
    ex.result.refusals.append(what)
    await _back(ex, out, q_start, frozenset() if cell is None else frozenset({cell}))
    if cell is not None:
        here = ex.grid.index_of(tuple(float(v) for v in ex.rig.executor.tip_m()))  # type: ignore[arg-type]
        if here == cell or ex.current == cell:
            await out_of_cell(ex, cell, np.asarray(tip, float))
    return what


#: The largest joint step between two poses the back-out passes through (the path the move
#: came by, not a straight joint move from where it stopped: that one may leave the path by
#: more than the stick's margin to an occupied cell; box family seed 7, a turn of the tool).
BACK_STEP_RAD = 0.05
#: The stick's cells within this of where it rests are open to it on the way back: an encoder
#: count at the tip (about 1 mm) and the joints' backlash taken up on the reversal (0.05 deg
#: each, about 0.4 mm at the tip per joint). Without it, an inside turn stopped 0.5 mm from an
#: occupied cell could not back out (family new seed 2 clutter: the run stopped).
BACK_OPEN_MARGIN_M = 0.003


def back_poses(out: MoveOutcome, q_start: np.ndarray) -> list[np.ndarray]:
    """The poses of the joint move's path from where it stopped back to ``q_start``, at most
    :data:`BACK_STEP_RAD` apart."""
    poses: list[np.ndarray] = []
    last: np.ndarray | None = None
    for q, _free in reversed(out.joint_path):
        q = np.asarray(q, float)
        if last is None or float(np.max(np.abs(q - last))) >= BACK_STEP_RAD:
            poses.append(q)
            last = q
    poses.append(np.asarray(q_start, float))
    return poses[1:] if len(poses) > 1 else poses


async def back_along_path(
    ex: RetractMixin,
    out: MoveOutcome,
    q_start: np.ndarray,
    what: str,
    leaving: frozenset = frozenset(),  # type: ignore[type-arg]
) -> None:
    """Back to ``q_start`` through the poses of the path the joint move ``out`` came by, the
    force watched as a retract's; a stop (``what`` did not get back) when it does not."""
    ex._reset_latch()
    ex.status.phase = "retract"
    for q in back_poses(out, q_start):
        # The stick may rest within a millimetre of a cell not known free (a move stopped
        # because the step ahead would have entered it): the first back step, measured to an
        # encoder count and across each joint's backlash on the reversal, can then read as
        # in it. The path back is the one the move came by: those cells are open to the
        # stick it is leaving (each leg from where it rests), as a line retract's are.
        near = ex._stick_cells_now(BACK_OPEN_MARGIN_M)
        back = await move_joints(ex.rig.executor, q, retract=True, open_cells=leaving | near)
        ex._backed(back, what)


async def _back(
    ex: RetractMixin,
    out: MoveOutcome,
    q_start: np.ndarray,
    leaving: frozenset,  # type: ignore[type-arg]
) -> None:
    """Back to ``q_start`` through the poses of the path the move came by, the force watched
    as a retract's; a stop when it does not get back."""
    await back_along_path(ex, out, q_start, "joint move back after a touch", leaving)
    if ex.rig.monitor.over_threshold:
        raise ExploreAborted(StopReason.CONTACT, "force still above threshold after backing out")
    ex._reset_latch()
