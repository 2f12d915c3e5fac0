"""A retract refused on the way back: the other safe ways out before the run stops.

A retract backs the stick out along the line it just came in on, the safest move there is:
every pose of that line was checked on the way in. It is still checked on the way back, and
the way back is not the way in to the tenth of a millimetre (the Jacobian loop tracks the
line within a fraction of a millimetre, the stick's axis within a fraction of a degree, and
the contact that stopped the probe pushed the arm aside). A stick that passed tangent to a
cell not known free on the way in can then read as entering it on the way back. Table family
seed 6 (a new seed, TENTH) with the entry fix: the probe of (1, 2, 2) from (2, 2, 2) met the
table's top 2.8 cm in; its retract was refused 1 cm back, "tool_stick with cell (1, 2, 1)"
(the stick passed within a millimetre of that occupied cell's corner on the way in, 0.3 mm
lower on the way back), and the run stopped (exit 4: "retract did not get back").

Before the run stops (:func:`retract_again`, called by the line retract when a collision
prediction stopped it, never after a contact or a force stop), in this order, each move
checked as every move is, with the same force ceiling as a retract:

1. **the same line again from where it stopped**, the cells the stick now rests in (within
   :data:`~hapex.runtime.joint_touch.BACK_OPEN_MARGIN_M`: an encoder count and the joints'
   backlash on the reversal) open to it as the cells it is leaving: the stop's overtravel
   carried it a fraction of a millimetre into the cell the prediction was about, and it can
   only leave it. Again while each try gets on by :data:`PROGRESS_M` at least, at most
   :data:`LINE_TRIES` times;
2. **the joint path back** to the joints the line move started from, when the retract heads
   for where that move started (the pose the arm was at, checked then): a joint move keeps
   the stick on the pose path it came by, not the line's reference, the same cells open.

What stays a stop: a retract that none of these gets back (its message as before), a contact
or a force on any of them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from hapex.core.control import StopReason
from hapex.runtime.explorer.near_space import near_space
from hapex.runtime.joint_touch import BACK_OPEN_MARGIN_M
from hapex.runtime.motion import MoveKind, MoveOutcome, move_joints

if TYPE_CHECKING:
    from hapex.core.grid import Index
    from hapex.runtime.explorer.retract import RetractMixin

#: At most this many tries of the line again from where the last one stopped.
LINE_TRIES = 3
#: A try that did not get this much nearer the line's end is not tried again.
PROGRESS_M = 0.001
#: The joint path back is taken when the retract heads for within this of where the last line
#: move started.
SAME_START_M = 0.002


def refused_on_the_way(ex: RetractMixin, out: MoveOutcome) -> bool:
    """The retract ``out`` stopped on a collision prediction alone (no contact, no force over
    the thresholds): the way back was refused, nothing was met."""
    ev = ex.rig.latch.event
    return (
        not out.reached
        and out.contact is None
        and ev is not None
        and ev.reason is StopReason.COLLISION_PREDICTED
        and not ex.rig.monitor.over_threshold
    )


async def retract_again(
    ex: RetractMixin, out: MoveOutcome, to_m: np.ndarray, leaving: frozenset[Index]
) -> MoveOutcome:
    """After the retract ``out`` to ``to_m`` was refused on the way (see
    :func:`refused_on_the_way`): the other ways out of the module doc, in order; the outcome
    of the last move made (reached when one got back)."""
    to = np.asarray(to_m, dtype=float)
    ex_ = ex.rig.executor
    first = ex.rig.latch.event
    why = first.detail if first is not None else ""
    for _ in range(LINE_TRIES):
        before = float(np.linalg.norm(ex_.tip_m() - to))
        opened = leaving | ex._stick_cells_now(BACK_OPEN_MARGIN_M)
        ex._reset_latch()
        out = await ex_.move_line(
            to, ex.retract_speed_mps, MoveKind.RETRACT, opened, near=near_space(ex)
        )
        if out.reached:
            ex.result.refusals.append(
                f"retract refused on the way ({why}): on again from where it stopped, "
                f"{_cells(opened)} open to the stick it is leaving"
            )
            return out
        if not refused_on_the_way(ex, out):
            return out
        if before - float(np.linalg.norm(ex_.tip_m() - to)) < PROGRESS_M:
            break
    start = getattr(ex, "_line_q0", None)
    if start is None or float(np.linalg.norm(ex_.tip_m(start) - to)) > SAME_START_M:
        return out
    opened = leaving | ex._stick_cells_now(BACK_OPEN_MARGIN_M)
    ex._reset_latch()
    back = await move_joints(ex_, start, retract=True, open_cells=opened)
    if back.reached:
        ex.result.refusals.append(
            f"retract refused on the way ({why}): back by the joint path to the pose the move "
            f"started from, {_cells(opened)} open to the stick it is leaving"
        )
    return back


def _cells(cells: frozenset[Index]) -> str:
    return ", ".join(str(c) for c in sorted(cells)) or "no cell"
