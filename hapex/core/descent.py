"""The descent of ``hapex probe``: the stick tip brought down onto the terrain at a point.

The tip goes down the vertical line through the requested point ``(x, y)`` (base frame): from
the height of the centre of the column's highest cell in reach, level by level (the heights of
the cell centres below), and at last to the grid's bottom face, the tip's sphere resting on it.
Leg ``h`` runs from level ``h`` to level ``h - 1`` (leg 0 to the bottom); it may open only the
column's next cell, ``(w, h - 1, d)``, to the stick. When no cell of the column can be reached
free (a box reaching into the top layer), the descent starts half a cell above the grid's top
(level ``H``, outside the grid, reached from in front of it over the top). The stick's
direction is that of the model the legs are swept with (:class:`hapex.core.sweep.SweepCache`):
which cells each leg needs known free follows from it.

The elevation at the point is read from the tip at the contact: the lowest point of the stick
is its tip's sphere, so the surface is one stick radius below the tip.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import Enum

from hapex.core.grid import GridSpec, Index
from hapex.core.sweep import Sweep, SweepCache

# How far the stick's surface stays inside the column on the descent's line: the stop after a
# contact and the retract carry the stick a few millimetres off the line (a line 1 mm inside
# the column had the retract's stick graze the neighbouring unknown cell, which stops the run).
EDGE_CLEARANCE_M = 0.003


class ProbeReason(str, Enum):
    """Why a request was answered as it was (``contact`` is the only one with an elevation)."""

    CONTACT = "contact"
    NO_CONTACT = "no_contact_above_grid_bottom"
    OUT_OF_REACH = "out_of_reach"  # the column has no cell the tip reaches
    NO_SAFE_APPROACH = "no_safe_approach"  # the free space the descent needs could not be made
    NO_SAFE_DESCENT = "no_safe_descent"  # the stick would cross occupied or unreachable space
    STOPPED = "stopped"  # the run stopped (operator, fault) before the answer
    # A contact that may have been the stick's side (hapex.core.tip_evidence), not checked
    # from a second direction: no elevation, the terrain no higher than ``lowest_m``.
    UNCONFIRMED = "unconfirmed_contact"

    @property
    def description(self) -> str:
        return _DESCRIPTIONS[self]


_DESCRIPTIONS = {
    ProbeReason.CONTACT: "the stick tip touched the terrain",
    ProbeReason.NO_CONTACT: "the tip went down to the grid's bottom without a contact",
    ProbeReason.OUT_OF_REACH: "the arm cannot put the stick tip over this point",
    ProbeReason.NO_SAFE_APPROACH: "the free space the descent needs could not be explored",
    ProbeReason.NO_SAFE_DESCENT: "going lower would take the stick or arm through space that "
    "is occupied or cannot be made known free",
    ProbeReason.STOPPED: "the run stopped before this request was answered",
    ProbeReason.UNCONFIRMED: "a contact no second stick direction could confirm as the tip's: "
    "the terrain is no higher than it",
}


def column_of(grid: GridSpec, at_m: tuple[float, float]) -> tuple[int, int] | None:
    """``(w, d)`` of the column holding the point ``(x, y)``, or None outside the grid."""
    x, y = at_m
    ox, oy, _ = grid.origin_m
    s = grid.cell_size_m
    w, d = int((y - oy) // s), int((x - ox) // s)
    if 0 <= w < grid.shape[0] and 0 <= d < grid.shape[2]:
        return (w, d)
    return None


@dataclass(frozen=True)
class Descent:
    """The vertical line of one request through its column.

    ``line_m`` is where the tip goes down: the requested ``at_m``, moved into the column by
    at most the tip's radius and ``EDGE_CLEARANCE_M`` when the point lies on or near a
    column's edge, so the stick stays in the one column whose next cell it may open."""

    grid: GridSpec
    at_m: tuple[float, float]
    column: tuple[int, int]
    start_h: int
    tip_radius_m: float
    line_m: tuple[float, float]

    def cell(self, h: int) -> Index:
        return (self.column[0], h, self.column[1])

    def at_level(self, h: int) -> Descent:
        return replace(self, start_h=h)

    def point(self, h: int) -> tuple[float, float, float]:
        """The tip at level ``h`` (``-1``: on the grid's bottom face)."""
        if h < 0:
            z = self.grid.origin_m[2] + self.tip_radius_m + 0.001
        else:
            z = self.grid.center_m(self.cell(h))[2]
        return (self.line_m[0], self.line_m[1], z)

    def leg_open(self, h: int) -> frozenset[Index]:
        """The one cell leg ``h`` may open to the stick (none for the last leg)."""
        return frozenset({self.cell(h - 1)}) if h > 0 else frozenset()

    @property
    def above_h(self) -> int:
        """The level above the grid's top (the tip half a cell over it, outside the grid): a
        descent starts there when no cell of the column can be reached free (a box reaching
        into the top layer)."""
        return self.grid.shape[1]

    def leg(self, sweeps: SweepCache, h: int) -> Sweep:
        """The sweep of leg ``h`` (from level ``h`` down; the IK seeded from the column's
        cell at that level, or its top cell for the level above the grid)."""
        seed = self.cell(min(h, self.above_h - 1))
        return sweeps.line(seed, self.point(h), self.point(h - 1), self.leg_open(h))

    def leg_needs(self, sweeps: SweepCache, h: int) -> frozenset[Index]:
        """The cells leg ``h`` needs known free: its sweep but for the cell it opens."""
        return self.leg(sweeps, h).needed - self.leg_open(h)

    def start(self, sweeps: SweepCache) -> Sweep:
        """From the centre of the start cell to the start of the line (inside that cell)."""
        c = self.grid.center_m(self.cell(self.start_h))
        return sweeps.line(self.cell(self.start_h), c, self.point(self.start_h))

    def levels(self, in_reach: frozenset[Index]) -> list[int]:
        """The column's levels in reach, lowest first."""
        return [h for h in range(self.grid.shape[1]) if self.cell(h) in in_reach]

    def needs_estimate(self, sweeps: SweepCache, in_reach: frozenset[Index]) -> int:
        """How many cells off the column a whole descent needs (its legs' sweeps)."""
        cells: set[Index] = set()
        for h in self.levels(in_reach):
            cells |= self.leg_needs(sweeps, h)
        return len({c for c in cells if (c[0], c[2]) != self.column})

    def elevation_m(self, contact_tip_z_m: float) -> float:
        return contact_tip_z_m - self.tip_radius_m


def descent_candidates(
    grid: GridSpec,
    at_m: tuple[float, float],
    in_reach: frozenset[Index],
    tip_radius_m: float,
) -> list[Descent]:
    """The descents that can answer ``at_m``: one per column in reach within the tip's radius
    of the point (one column inside, up to four at a corner), the line moved into each column
    just enough for the tip's sphere; the column holding the point first. Empty when the point
    is outside the grid or no such column has a cell in reach."""
    s = grid.cell_size_m
    ox, oy, _ = grid.origin_m
    margin = tip_radius_m + EDGE_CLEARANCE_M
    x, y = at_m
    out: list[tuple[float, Descent]] = []
    home = column_of(grid, at_m)
    for dw in (-1, 0, 1):
        for dd in (-1, 0, 1):
            if home is None:
                continue
            w, d = home[0] + dw, home[1] + dd
            if not (0 <= w < grid.shape[0] and 0 <= d < grid.shape[2]):
                continue
            y_lo, x_lo = oy + w * s + margin, ox + d * s + margin
            line = (
                min(max(x, x_lo), x_lo + s - 2 * margin),
                min(max(y, y_lo), y_lo + s - 2 * margin),
            )
            shift = math.hypot(line[0] - x, line[1] - y)
            if shift > math.sqrt(2.0) * margin + 1e-9:
                continue
            col = Descent(grid, at_m, (w, d), 0, tip_radius_m, line)
            levels = col.levels(in_reach)
            if levels:
                out.append((shift if (w, d) != home else -1.0, replace(col, start_h=levels[0])))
    return [c for _, c in sorted(out, key=lambda t: (t[0], t[1].column))]
