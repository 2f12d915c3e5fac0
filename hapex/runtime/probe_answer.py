"""What ``hapex probe`` answers: one request's answer (:class:`ProbeAnswer`), every contact's
tip position (:class:`ContactPoint`), and how one descent ended (:class:`DescentOutcome`)."""

from __future__ import annotations

from dataclasses import dataclass, field

from hapex.core.descent import ProbeReason
from hapex.core.grid import Index


@dataclass(frozen=True)
class ContactPoint:
    """One contact: the tip position when it was felt (base frame, m) and what it was."""

    t_s: float
    tip_m: tuple[float, float, float]
    kind: str  # "descent", "descent_unconfirmed", "probe", "transit" or "joint"
    cell: Index | None
    request: int | None
    lateral_n: float
    axial_n: float


@dataclass
class ProbeAnswer:
    at_m: tuple[float, float]
    elevation_m: float | None
    reason: ProbeReason
    detail: str = ""
    column: tuple[int, int] | None = None
    contact_tip_m: tuple[float, float, float] | None = None
    # Without a contact: the lowest the tip went down the line (the terrain is below it).
    lowest_m: float | None = None
    line_m: tuple[float, float] | None = None  # where the tip went down (see Descent.line_m)
    cells_explored: int = 0  # cells classified while answering this request
    contacts: int = 0  # contacts felt while answering it (the descent's and the probes')
    tool_path_m: float = 0.0
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    direction_deg: tuple[float, float] | None = None  # (pitch, yaw) of the stick's direction
    directions_tried: int = 1
    # Each direction tried, in order: (pitch, yaw), its reason, the lowest tip (m) or None.
    attempts: list[dict[str, object]] = field(default_factory=list)
    # A contact's (see DescentOutcome): the tip's by itself, and the cell the tip was in.
    tip_evident: bool = False
    contact_cell: Index | None = None
    # The directions whose descents agree on the contact (pitch, yaw), when it was confirmed.
    confirmed_by: list[tuple[float, float]] = field(default_factory=list)

    def to_dict(self) -> dict[str, object]:
        return {
            "at_m": list(self.at_m),
            "elevation_m": self.elevation_m,
            "reason": self.reason.value,
            "detail": self.detail,
            "column": list(self.column) if self.column else None,
            "contact_tip_m": list(self.contact_tip_m) if self.contact_tip_m else None,
            "lowest_m": self.lowest_m,
            "line_m": list(self.line_m) if self.line_m else None,
            "cells_explored": self.cells_explored,
            "contacts": self.contacts,
            "tool_path_m": self.tool_path_m,
            "sim_time_s": self.sim_time_s,
            "wall_time_s": self.wall_time_s,
            "direction_deg": list(self.direction_deg) if self.direction_deg else None,
            "directions_tried": self.directions_tried,
            "attempts": self.attempts,
            "confirmed_by": [list(d) for d in self.confirmed_by],
        }


@dataclass
class DescentOutcome:
    """How a descent ended (internal)."""

    reason: ProbeReason | None = None
    detail: str = ""
    tip_m: tuple[float, float, float] | None = None
    needs: frozenset[Index] = field(default_factory=frozenset)
    # A contact's: whether it is the tip's by itself (hapex.core.tip_evidence), and the cell the
    # tip was in (classified occupied only once the contact is the tip's).
    tip_evident: bool = False
    cell: Index | None = None
