"""The space a transit slows near: the cells of the grid not known free.

A free cell next to one not known free may hold a sliver of that cell's obstacle, beside the
cell's probe line at most half a cell less the stick's radius deep
(:mod:`hapex.core.swept_clearance`; deeper past the line's end); a transit or a retract
whose stick passes nearer than that to such a cell flies that stretch as a probe would enter an
unknown cell (:mod:`hapex.runtime.motion.near_zones`). (A retract backs out past what it just
touched: at transit speed beside an occupied cell, the predicted-collision check stopped one
part-way, box family seed 5.) ``[motion] slow_near_unknown = false`` turns it off
(the grid-aligned simulated worlds hold no slivers; a real obstacle always may).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from hapex.core.map import CellState
from hapex.runtime.motion.near_zones import NearSpace

if TYPE_CHECKING:
    from hapex.runtime.explorer.bookkeeping import ExplorerCore


def near_space(core: ExplorerCore) -> NearSpace | None:
    """The cells not known free as boxes, with the sliver depth and the probe speed; None when
    the profile turns the slow-down off or every cell is free."""
    if not core.rig.profile.motion.slow_near_unknown:
        return None
    grid, cells = core.grid, core.map
    los, his = [], []
    for c in grid.indices():
        if cells.state(c) is not CellState.FREE:
            lo, hi = grid.cell_bounds_m(c)
            los.append(lo)
            his.append(hi)
    if not los:
        return None
    within_m = max(0.0, grid.cell_size_m / 2.0 - core.rig.profile.tool.stick_radius_m)
    return NearSpace(np.asarray(los), np.asarray(his), within_m, core.probe_speed_mps)
