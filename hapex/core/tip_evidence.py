"""Was it the tip? What a descent's contact says about the terrain under the request's point.

A 3-axis sensor at the stick's root reads the force, not where along the stick it acts. A
descent takes the tip's height at the contact for the terrain's, but the stick's side can
touch first: something higher than the tip under the stick's body (a box's edge, a sliver of a
box in a cell held free: what *free* promises is the probe line swept, not the cell's volume).
The box family's seed 6 floor request was answered 3.7 cm beside the truth that way: a level
stick's side lay on a box top while its tip hung over the floor (BENCHMARKS.md 6b).

Two facts settle it:

- **The terrain at the point is never above a descent's tip.** The tip went down the line to
  where the arm stopped, so whatever it felt there, side or tip, nothing is above that height
  at the point: every contact is an upper bound, and so is the lowest height a descent passed
  without one.
- **A side contact depends on the stick's direction; the tip's does not.** The tip is a sphere
  going straight down: on any surface it stops at the same height whichever way the stick
  trails behind it. A side contact stops it where the body meets what lies under it, which moves
  with the body. Two descents at different directions whose contacts agree (within
  ``CONFIRM_TOLERANCE_M``) both met the terrain with the tip; a second descent that gets lower
  at the point shows the first contact was the side's.

One contact confirms itself only where the stick points straight down (within the probe rule's
axial cone): its body is then a vertical cylinder over the tip, whose side can only be pushed
sideways, so a contact whose axial force is the larger is the tip's. Elsewhere a second
direction confirms. A level stick's body is as low as its tip: its side lies flat on a box top
under it and reads the top's very height, so two level sticks over one top would agree on a
wrong height; a level stick's contact is confirmed only by a stick tilted at least
``TILTED_MIN_PITCH_DEG`` down (whose side would meet that top's edge at another height). A
stick pointing up does not descend (``descent_pitch_refusal``): its root is lower than its tip.

Heights here are the tip centre's (m, base frame), as the descent reports them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

# Two tip contacts at one point, from two directions, differ by the stick's sinking in before
# the force passes its threshold (about 1 to 2 mm at 2000 N/m: 2 N lateral, 4 N axial) and the
# tip's stop; the box family's answers fell 1.0 to 2.2 mm under the truth (BENCHMARKS.md 6b).
CONFIRM_TOLERANCE_M = 0.003
# A stick tilted at least this far down rises behind its tip enough for its side to meet an
# edge at another height than another direction's (BENCHMARKS.md 6b: the box family's
# answers at 30 to 50 degrees down; 15 is the shipped profile's own tilt).
TILTED_MIN_PITCH_DEG = 15.0


def pitch_deg(axis_base: np.ndarray) -> float:
    """How far down the stick points (degrees; negative: up)."""
    a = np.asarray(axis_base, float)
    return math.degrees(math.asin(max(-1.0, min(1.0, -float(a[2]) / float(np.linalg.norm(a))))))


def descent_pitch_refusal(axis_base: np.ndarray, min_pitch_deg: float) -> str | None:
    """Why a stick pointing along ``axis_base`` (root to tip, base frame) may not descend: its
    tip is not the lowest point of the stick by ``min_pitch_deg``; None when it may."""
    pitch = pitch_deg(axis_base)
    if pitch + 1e-9 < min_pitch_deg:
        return (
            f"the stick points {pitch:.0f} degrees down, under the {min_pitch_deg:.0f} a descent "
            "needs: its root would be lower than its tip"
        )
    return None


def tip_evident(
    axis_base: np.ndarray, lateral_n: float, axial_n: float, axial_max_deg: float
) -> bool:
    """A contact that is the tip's by itself: the stick within ``axial_max_deg`` of straight
    down and the axial force at least the lateral one (see the module doc)."""
    a = np.asarray(axis_base, float)
    cos_down = -float(a[2]) / float(np.linalg.norm(a))
    return cos_down >= math.cos(math.radians(axial_max_deg)) and axial_n >= lateral_n


class Verdict(str, Enum):
    OPEN = "open"  # nothing felt yet, or a contact waiting for a second direction
    CONFIRMED = "confirmed"  # the tip met the terrain at ``elevation``


@dataclass(frozen=True)
class Observation:
    """One descent at the point: a contact at ``tip_z_m`` (``contact``), or none down to it."""

    direction: int
    tip_z_m: float
    contact: bool
    evident: bool = False
    tilted: bool = True  # the stick at least TILTED_MIN_PITCH_DEG down


@dataclass
class TipEvidence:
    """The descents at one request's point, and what they settle (see the module doc)."""

    tolerance_m: float = CONFIRM_TOLERANCE_M
    seen: list[Observation] = field(default_factory=list)

    def add(self, obs: Observation) -> None:
        self.seen.append(obs)

    @property
    def lowest_passed_m(self) -> float:
        """The lowest tip height a descent reached at the point without a contact."""
        return min((o.tip_z_m for o in self.seen if not o.contact), default=math.inf)

    @property
    def standing(self) -> list[Observation]:
        """Contacts no descent has got lower than: each still may be the tip's."""
        low = min((o.tip_z_m for o in self.seen), default=math.inf)
        return [o for o in self.seen if o.contact and o.tip_z_m <= low + self.tolerance_m]

    @property
    def verdict(self) -> Verdict:
        return Verdict.CONFIRMED if self.confirmed_tip_z_m is not None else Verdict.OPEN

    @property
    def confirmed_tip_z_m(self) -> float | None:
        """The tip's height on the terrain, once settled: a standing contact that confirms
        itself, or standing ones of two directions or more, one of them tilted (the lowest)."""
        standing = self.standing
        evident = [o for o in standing if o.evident]
        if evident:
            return min(o.tip_z_m for o in evident)
        if len({o.direction for o in standing}) >= 2 and any(o.tilted for o in standing):
            return min(o.tip_z_m for o in standing)
        return None

    def confirms(self, tilted: bool) -> bool:
        """Whether a contact of a (``tilted`` or level) stick agreeing with the candidate would
        confirm it: a level one confirms only a tilted one."""
        cand = self.candidate
        return cand is not None and (tilted or cand.tilted)

    @property
    def candidate(self) -> Observation | None:
        """The lowest standing contact, waiting for a second direction; None without one."""
        standing = self.standing
        return min(standing, key=lambda o: o.tip_z_m) if standing else None

    @property
    def refuted(self) -> list[Observation]:
        """Contacts a lower descent at the point showed were not the tip's."""
        keep = {id(o) for o in self.standing}
        return [o for o in self.seen if o.contact and id(o) not in keep]
