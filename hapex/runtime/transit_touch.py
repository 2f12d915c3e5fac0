"""A stick touch during a transit: a touch, not the end of the run (explore and probe alike).

A transit runs through cells the map holds free: a probe's stick swept each one's probe line
(the line through its centre) without a touch, which says nothing of the rest of the cell. A
box may fill a sliver of a cell off that line, and a transit off the cell centres (a
shortcut across corners, a move onto a descent's line) can meet it. The contact stops the arm
as any contact does (the executor's reflex); then, here (:func:`on_transit_touch`, called by
the explorer's one-line move for every transit that ends on a contact):

1. the touch is placed: the cell holding the leading point of the tip's sphere (the tip at
   the contact plus one stick radius along the motion);
2. it is recorded as every contact is (``contacts.csv``, the PLY's contact points, the
   prober's ``contact_points.csv`` with the kind ``transit``);
3. the cell, held free, becomes occupied as a **correction**
   (:meth:`hapex.core.map.ExplorationMap.correct`: the journal and the map file say it was
   free and why it changed; the run's summary counts them), and the scene makes it an
   obstacle;
4. the arm backs out the way it came, to where the move started (the last point known good);
   when that point is in the corrected cell, on out of it into a free neighbour, away from the
   touch, or out of the grid into the space known free beside it;
5. the move reports itself not reached: its caller re-plans with the corrected map.

What stays a stop (:class:`~hapex.runtime.explorer.ExploreAborted`, the arm at rest first):

- a force while the arm had not moved from the move's start (less than
  :data:`STATIONARY_M`): nothing the stick's motion met, so nothing to place; unless backing
  a few millimetres the way the last move came frees the stick
  (:meth:`~hapex.runtime.explorer.retract.RetractMixin.ease_off`: it came to rest pressed
  against a sliver its last move met), when the caller re-plans;
- a touch outside the grid, or in a cell the map does not hold free: the map cannot hold it;
- a touch within :data:`SAME_PLACE_M` of an earlier transit touch of the run: the first one's
  correction keeps every later transit's stick out of its cell, so meeting the same point
  again says the touch was not where it was placed (the stick's side, not its tip, or
  something that moves), and correcting cell after cell would not end;
- a touch by anything but the stick is no contact here: the arm's own parts are checked
  against the scene before and during every move, and a hit is another stop reason.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from hapex.core.approach import check_line
from hapex.core.control import StopReason
from hapex.core.grid import Index
from hapex.runtime.explorer.status import ExploreAborted
from hapex.runtime.motion import MoveKind, MoveOutcome

if TYPE_CHECKING:
    from hapex.runtime.explorer.retract import RetractMixin

#: The tip moved less than this from the move's start: a force while stationary.
STATIONARY_M = 0.0005
#: A second transit touch this near an earlier one is the same place (the tip's size and the
#: stop's overtravel, millimetres each, are well inside it).
SAME_PLACE_M = 0.01


def touched_cell(ex: RetractMixin, out: MoveOutcome) -> Index | None:
    """The cell holding the leading point of the tip's sphere at the contact (None: outside
    the grid)."""
    assert out.contact_tip_m is not None
    tip = np.asarray(out.contact_tip_m, float)
    u = tip - np.asarray(out.start_m, float)
    n = float(np.linalg.norm(u))
    lead = tip + (ex.rig.profile.tool.stick_radius_m * u / n if n > 1e-9 else 0.0)
    return ex.grid.index_of((float(lead[0]), float(lead[1]), float(lead[2])))


async def on_transit_touch(ex: RetractMixin, out: MoveOutcome) -> None:
    """Handle a transit that ended on a stick contact (see the module doc): recorded, the cell
    corrected, backed out; raises :class:`ExploreAborted` for what stays a stop."""
    assert out.contact is not None
    ev = out.contact
    tip = out.contact_tip_m
    force = f"lateral {ev.lateral_n:.2f} N, axial {ev.axial_n:.2f} N"
    if tip is None:
        raise ExploreAborted(
            StopReason.CONTACT, f"contact during transit, no tip position: {force}"
        )
    at = tuple(round(float(v), 4) for v in tip)
    cell = touched_cell(ex, out)
    if float(np.linalg.norm(np.asarray(tip) - np.asarray(out.start_m))) < STATIONARY_M:
        ex._record_contact(out, None)
        if await ex.ease_off():
            return  # off what pressed the stick at rest; the caller re-plans
        raise ExploreAborted(
            StopReason.CONTACT,
            f"force while stationary at {at} m (before the transit moved): {force}",
        )
    earlier = [
        p for p in ex.transit_touches if float(np.linalg.norm(np.asarray(p) - tip)) < SAME_PLACE_M
    ]
    ex.transit_touches.append(at)
    record_touch(ex, out, cell)
    start = np.asarray(out.start_m, float)
    stop = earlier or cell is None or not ex.map.is_free(cell)
    if stop:
        # Off what it touched first, the way it came; then the stop says why.
        await ex._retract(start, frozenset() if cell is None else frozenset({cell}), via_m=tip)
    if earlier:
        raise ExploreAborted(
            StopReason.CONTACT,
            f"contact during transit at {at} m again, within {SAME_PLACE_M * 1000:.0f} mm of an "
            f"earlier transit touch at {earlier[0]} m: the map cannot place what is touched "
            f"({force})",
        )
    if cell is None or not ex.map.is_free(cell):
        state = "outside the grid" if cell is None else f"in {cell}, {ex.map.state(cell).value}"
        raise ExploreAborted(
            StopReason.CONTACT, f"contact during transit at {at} m, {state}: {force}"
        )
    correct(
        ex, cell, f"the stick touched it during a transit, tip at {at} m ({force})", "a transit"
    )
    # Back the way it came, to where the move started. (A touch hard enough that backing out
    # pushes harder than the stop left it, or overloads the sensor, is the retract's own stop:
    # the run ends there, the cell corrected and the touch recorded.)
    await ex._retract(start, frozenset({cell}), via_m=np.asarray(tip, float))
    here = ex.grid.index_of(tuple(float(v) for v in ex.rig.executor.tip_m()))  # type: ignore[arg-type]
    if here == cell or ex.current == cell:
        await out_of_cell(ex, cell, np.asarray(tip, float))


def correct(ex: RetractMixin, cell: Index, why: str, during: str) -> None:
    """Make the free ``cell`` occupied as a correction (``why`` kept with it in the map and
    the journal), an obstacle in the scene from now on."""
    change = ex.map.correct(cell, why)
    if change is not None:
        ex._change_count += 1
        if ex.rig.scene is not None:
            ex.rig.scene.set_obstacle(cell)
        if ex.journal is not None:
            ex.journal(change)
        ex._notify(f"{cell} corrected free -> occupied: touched during {during}")


def record_touch(
    ex: RetractMixin, out: MoveOutcome, cell: Index | None, kind_now: str = "transit"
) -> None:
    """Record the contact as every contact is, with the kind ``kind_now`` in the prober's
    contact points."""
    kind = getattr(ex, "_contact_kind", None)
    if kind is not None:
        ex._contact_kind = kind_now  # type: ignore[attr-defined]
    try:
        ex._record_contact(out, cell)
    finally:
        if kind is not None:
            ex._contact_kind = kind  # type: ignore[attr-defined]


async def out_of_cell(ex: RetractMixin, cell: Index, touch_m: np.ndarray) -> None:
    """From the centre of ``cell`` (now occupied) into a free face neighbour, or out of the
    grid into the space known free beside it (in front of a nearest-layer cell; over a top-row
    one when the profile holds the space over the grid free), the one farthest from the touch
    first, by a checked straight line; a stop when there is none."""
    c = np.asarray(ex.center(cell))
    away = touch_m - c
    ways: list[tuple[Index | None, np.ndarray]] = [
        (n, np.asarray(ex.center(n))) for n in ex.grid.neighbours6(cell) if ex.map.is_free(n)
    ]
    if cell[2] == 0:
        ways.append((None, ex.front_point(cell)))
    if cell[1] == ex.grid.shape[1] - 1 and ex.rig.profile.grid.above_known_free:
        ways.append((None, c + np.array([0.0, 0.0, ex.grid.cell_size_m])))
    ways.sort(key=lambda w: float(np.dot(w[1] - c, away)))
    q = ex.rig.executor.measured_q()
    for n, p in ways:
        chk = check_line(ex.rig.model, ex.rig.scene, q, p, frozenset({cell}))
        if not chk.ok:
            continue
        ex._reset_latch()
        ex.status.phase = "out of a corrected cell"
        mv = await ex.rig.executor.move_line(
            p, ex.retract_speed_mps, MoveKind.RETRACT, frozenset({cell})
        )
        ex._check_abort(mv)
        if mv.reached:
            ex.current = n  # None: out of the grid
            return
        break
    raise ExploreAborted(
        StopReason.CONTACT,
        f"touched during a transit in {cell}, where the arm rests, and no checked line leads "
        "out of it into a free cell",
    )
