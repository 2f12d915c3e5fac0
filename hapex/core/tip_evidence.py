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
  trails behind it. A side contact stops it where the body meets what lies under it: an edge
  at horizontal distance ``delta`` from the point, across the body's heading at angle ``a``,
  meets a body pitched ``p`` down when the tip is ``delta * tan(p) / cos(a)`` under the edge.
  Two directions whose contacts agree (within ``CONFIRM_TOLERANCE_M``) both met the terrain
  with the tip, **provided no edge could give both the same height**: two sticks of the same
  pitch mirrored about an edge's normal do (box family seed 15: 30 down, 30 left and 30
  right both met one box edge across the grid's depth, at one height, 2.3 cm over the true
  top), and for any two headings some edge direction makes ``tan(p) / cos(a)`` equal. So the
  pairs that confirm are: the same heading with pitches whose tangents differ by at least
  ``CONFIRM_MIN_TAN_STEP`` (the heights then differ by ``delta`` times that for every edge: 3 mm
  once the edge is 1 cm off), or one stick straight down (its body crosses no edge off the
  tip's radius); or three sticks of three headings that no one straight edge beyond the tip's
  reach could have met at their heights (:func:`hapex.core.tip_pairs.one_edge_explains`: one
  edge gives two headings one height at one edge direction and three only nearly, but nearly
  is within the tolerance: 45 down / 30 left, 35 down / 60 left and 30 down / 30 right meet an
  edge 1 cm behind within 0.6 mm, 3 cm behind within 2.8 mm). A second descent that gets
  lower at the point shows the first contact was the side's.

One contact confirms itself only where the stick points straight down (within the probe rule's
axial cone): its body is then a vertical cylinder over the tip, whose side can only be pushed
sideways, so a contact whose axial force is the larger is the tip's. A level stick's body is
as low as its tip (its side lies flat on a box top under it and reads the top's very height):
it confirms only with a steeper stick of its heading. A stick pointing up does not descend
(``descent_pitch_refusal``): its root is lower than its tip.

**The same stick, a little further back.** A side contact on an edge rises by ``s tan(p)`` when
the point moves ``s`` back along the stick's heading (the edge is then ``s cos(a)`` nearer
along the body, whatever its direction ``a``); a tip on a flat top stays where it was. So a
second descent of the same direction at a point ``shift_m`` back (``SHIFT_RISE *
SHIFT_TOLERANCE_M / tan(p)``: the rise is three times the test's tolerance) that agrees
within that tolerance confirms the first, for sticks at least ``SHIFT_MIN_PITCH_DEG`` down
(a shallower one would need a shift that leaves small tops; a point within
``SHIFT_TOLERANCE_M / tan(p)`` of an edge at its own height could agree falsely, 5.6 mm at 15
degrees, about the tip's radius). No turn of the tool: the cheapest proof where the top is
flat; where it is not, the two disagree and nothing is confirmed.

**Or a little further forward.** The same argument with ``-s``: moved ``s`` forward along the
heading, the edge is ``s cos(a)`` further along the body and a side contact on it falls by
``s tan(p)``; a tip on a flat top stays. So where the descent ``s`` back felt nothing (the
stick, further back, would cross a cell known occupied: box family seeds 5 and 10, a box behind
the point standing into the cells the body passes) or is no shift (below), the same stick
``s`` forward checks the contact (its body then further from what stands behind). A shift is
one only along the heading: the second line is the first moved by ``s`` along it
(:func:`is_shift`); a line the descent moves into its column (a point near a column's edge)
by another amount, or across the heading (moved across it, a side contact on an edge square to
the heading stays at its height: the body meets that edge at the same distance along it),
checks nothing, and is not made.

**A shift that disagrees.** The pairs' argument leaves the edges near the tip: the stick's
radius puts its underside ``r / cos(p)`` under its axis, so two pitches of one heading over an
edge 6 to 10 mm behind the tip agree within ``CONFIRM_TOLERANCE_M`` (30 and 45 down: 1.0 mm
for an edge 6 mm behind, 2.9 mm for 10 mm; measured on a capsule coming down,
tests/test_tip_evidence.py), where the tip's sphere just misses it. Box family seed 17 was
answered 2.6 cm over the truth so: its descent line, moved 1.2 cm from the request into a
column, passed 7 mm in front of a taller box's edge, and 30 and 45 down touched that edge at
one height. The shift test sees such an edge: the same stick moved back rises on it (there by
4.7 mm). So a contact whose shift (a true one, with a contact) disagreed is not the tip's as far
as the pairs and the three headings go (``shift_refuted``): only a check of its own (straight
down) confirms it; it still bounds the terrain, and a lower descent still refutes it.

**The stick's radius in the pairs** (:mod:`hapex.core.tip_pairs`): the body is a cylinder of
the tip's radius, not a line; a pair of one heading confirms only when the shallower stick's
contact is above the steeper's by less than any side contact beyond the tip's reach would put it.

**One line.** Heights at one point only: a descent's line is the request's point moved into a
column (up to 1.3 cm at a column's corner, :class:`hapex.core.descent.Descent`), and two
directions may take two columns. Contacts on two lines are heights of two places: one refutes
or confirms the other only on the same line (``SAME_LINE_M``), and the answer says which line.

Heights here are the tip centre's (m, base frame), as the descent reports them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from hapex.core.tip_pairs import (
    CONFIRM_MIN_TAN_STEP,
    PAIR_REACH_M,
    PAIR_SINK_M,
    SAME_HEADING_DEG,
    SAME_LINE_M,
    STRAIGHT_DOWN_MIN_PITCH_DEG,
    TIP_RADIUS_M,
    heading_deg,
    independent,
    one_edge_explains,
    pair_agrees,
    pair_side_step_m,
    pitch_deg,
    same_line,
)

__all__ = [
    "CONFIRM_MIN_TAN_STEP",
    "CONFIRM_TOLERANCE_M",
    "PAIR_REACH_M",
    "PAIR_SINK_M",
    "SAME_HEADING_DEG",
    "SAME_LINE_M",
    "STRAIGHT_DOWN_MIN_PITCH_DEG",
    "TIP_RADIUS_M",
    "Observation",
    "TipEvidence",
    "Verdict",
    "descent_pitch_refusal",
    "heading_deg",
    "independent",
    "one_edge_explains",
    "is_shift",
    "pair_agrees",
    "pair_side_step_m",
    "pitch_deg",
    "same_line",
    "shift_lines",
    "shift_m",
    "tip_evident",
]

# Two tip contacts at one point, from two directions, differ by the stick's sinking in before
# the force passes its threshold (about 1 to 2 mm at 2000 N/m: 2 N lateral, 4 N axial) and the
# tip's stop; the box family's answers fell 1.0 to 2.2 mm under the truth (BENCHMARKS.md 6b).
CONFIRM_TOLERANCE_M = 0.003
# The shift test (see the module doc): its tolerance (the same stick's two contacts on one flat
# top differed by 1.0 mm at most in 37 tests of the box family, BENCHMARKS.md 6b; the side's
# rose 6.5 and 6.8 mm where 6 were expected), sticks at least this far down, shifts within these.
SHIFT_TOLERANCE_M = 0.0015
# How many tolerances a side contact rises by at the shift (2.7 at 15 degrees, where the shift
# is at its largest).
SHIFT_RISE = 3.0
SHIFT_MIN_PITCH_DEG = 15.0
SHIFT_MIN_M = 0.005
SHIFT_MAX_M = 0.015
# How near the shifted descent's line must be to the first's moved along the heading (a line
# moved into its column by another amount is no shift: see the module doc).
SHIFT_LINE_TOLERANCE_M = 0.0005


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


def shift_m(axis_base: np.ndarray, tolerance_m: float = SHIFT_TOLERANCE_M) -> float | None:
    """How far back along its heading a stick along ``axis_base`` checks a contact (the shift
    test, see the module doc); None for a stick too shallow or straight down."""
    p = pitch_deg(axis_base)
    if p < SHIFT_MIN_PITCH_DEG - 1e-6 or p >= STRAIGHT_DOWN_MIN_PITCH_DEG:
        return None
    return min(SHIFT_MAX_M, max(SHIFT_MIN_M, SHIFT_RISE * tolerance_m / math.tan(math.radians(p))))


def shift_lines(
    line_m: tuple[float, float], axis_base: np.ndarray, s_m: float
) -> tuple[tuple[float, float], tuple[float, float]]:
    """The shift test's two lines for a contact on ``line_m`` of a stick along ``axis_base``:
    ``s_m`` back along its heading first, then ``s_m`` forward (see the module doc)."""
    a = np.asarray(axis_base, float)
    h = a[:2] / float(np.linalg.norm(a[:2]))
    x, y = float(line_m[0]), float(line_m[1])
    back = (x - s_m * float(h[0]), y - s_m * float(h[1]))
    forward = (x + s_m * float(h[0]), y + s_m * float(h[1]))
    return back, forward


def is_shift(
    first_m: tuple[float, float],
    second_m: tuple[float, float],
    axis_base: np.ndarray,
    s_m: float,
    tolerance_m: float = SHIFT_LINE_TOLERANCE_M,
) -> bool:
    """Whether the line ``second_m`` is ``first_m`` moved ``s_m`` back or forward along the
    heading of a stick along ``axis_base``, within ``tolerance_m`` (only then does its contact
    check the first's: see the module doc)."""
    d = np.asarray(second_m, float) - np.asarray(first_m, float)
    return any(
        float(np.linalg.norm(d - (np.asarray(p) - np.asarray(first_m)))) <= tolerance_m
        for p in shift_lines(first_m, axis_base, s_m)
    )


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
    axis: tuple[float, float, float] = (0.0, 0.0, -1.0)  # the stick's, root to tip (base)
    line_m: tuple[float, float] | None = None  # where the tip went down (None: not known)


@dataclass
class TipEvidence:
    """The descents at one request's point, and what they settle (see the module doc)."""

    tolerance_m: float = CONFIRM_TOLERANCE_M
    tip_radius_m: float = TIP_RADIUS_M
    seen: list[Observation] = field(default_factory=list)
    # Contacts the shift test confirmed (ids of observations in ``seen``), and those whose
    # shifted descent met a contact that disagreed (see the module doc).
    shift_confirmed: set[int] = field(default_factory=set)
    shift_refuted: set[int] = field(default_factory=set)

    def add(self, obs: Observation) -> None:
        self.seen.append(obs)

    def add_shifted(self, of: Observation, tip_z_m: float | None) -> bool:
        """The shift test's descent for the contact ``of``: its contact's tip height (None
        without one); True when it agrees (``of`` confirmed)."""
        ok = tip_z_m is not None and abs(tip_z_m - of.tip_z_m) <= SHIFT_TOLERANCE_M
        if ok:
            self.shift_confirmed.add(id(of))
        elif tip_z_m is not None:
            self.shift_refuted.add(id(of))
        return ok

    @property
    def lowest_passed_m(self) -> float:
        """The lowest tip height a descent reached at the point without a contact."""
        return min((o.tip_z_m for o in self.seen if not o.contact), default=math.inf)

    def on_line(self, line_m: tuple[float, float] | None) -> list[Observation]:
        """The descents down ``line_m`` (:func:`same_line`)."""
        return [o for o in self.seen if same_line(o.line_m, line_m)]

    @property
    def standing(self) -> list[Observation]:
        """Contacts no descent down their line has got lower than: each still may be the
        tip's (a lower descent down another line measured another place)."""
        out = []
        for o in self.seen:
            low = min(p.tip_z_m for p in self.on_line(o.line_m))
            if o.contact and o.tip_z_m <= low + self.tolerance_m:
                out.append(o)
        return out

    def _provable_on(self, line_m: tuple[float, float] | None) -> list[Observation]:
        return [
            o for o in self.standing
            if same_line(o.line_m, line_m) and id(o) not in self.shift_refuted
        ]  # fmt: skip

    @property
    def provable(self) -> list[Observation]:
        """The standing contacts another direction may confirm: not shift-refuted."""
        return [o for o in self.standing if id(o) not in self.shift_refuted]

    @property
    def verdict(self) -> Verdict:
        return Verdict.CONFIRMED if self.confirmed_tip_z_m is not None else Verdict.OPEN

    @property
    def confirmed(self) -> list[Observation]:
        """The contacts that settle the terrain, all down one line (empty while open): a
        standing contact that confirms itself, one the shift test confirmed, two of
        :func:`independent` directions whose heights :func:`pair_agrees`, or three headings;
        with the standing contacts of that line that agree with them."""
        standing = sorted(self.standing, key=lambda o: o.tip_z_m)
        evident = [o for o in standing if o.evident]
        if evident:
            return evident
        for first in standing:
            line = [o for o in standing if same_line(o.line_m, first.line_m)]
            if any(id(o) in self.shift_confirmed for o in line):
                return [o for o in line if id(o) not in self.shift_refuted or
                        id(o) in self.shift_confirmed]  # fmt: skip
            provable = self._provable_on(first.line_m)
            for i, a in enumerate(provable):
                for b in provable[i + 1 :]:
                    if (
                        a.direction != b.direction
                        and independent(np.asarray(a.axis), np.asarray(b.axis), self.tip_radius_m)
                        and pair_agrees(a.tip_z_m, a.axis, b.tip_z_m, b.axis, self.tip_radius_m)
                    ):
                        return provable
            if len(_headings(o.axis for o in provable)) >= 3 and not one_edge_explains(
                [o.tip_z_m for o in provable], [o.axis for o in provable], self.tip_radius_m
            ):
                return provable
        return []

    @property
    def confirmed_tip_z_m(self) -> float | None:
        """The tip's height on the terrain, once settled (:attr:`confirmed`, the lowest)."""
        group = self.confirmed
        return min(o.tip_z_m for o in group) if group else None

    @property
    def confirmed_line_m(self) -> tuple[float, float] | None:
        """The line the settling contacts went down (None while open, or not known)."""
        group = self.confirmed
        return group[0].line_m if group else None

    def confirms(self, axis: np.ndarray, line_m: tuple[float, float] | None = None) -> bool:
        """Whether an agreeing contact of a stick along ``axis`` down ``line_m`` (the
        candidate's line when None) would confirm the standing ones there: independent of one
        of them, or a third heading."""
        cand = self.candidate
        if cand is None:
            return False
        if line_m is not None and not same_line(line_m, cand.line_m):
            return False
        provable = self._provable_on(cand.line_m)
        r = self.tip_radius_m
        if any(independent(np.asarray(o.axis), np.asarray(axis), r) for o in provable):
            return True
        heads = _headings(o.axis for o in provable)
        if len(heads) < 2 or len(_headings([*(o.axis for o in provable), axis])) < 3:
            return False
        zs = [o.tip_z_m for o in provable] + [cand.tip_z_m]
        return not one_edge_explains(zs, [*(o.axis for o in provable), tuple(axis)], r)

    @property
    def candidate(self) -> Observation | None:
        """The lowest standing contact, waiting for a second direction; None without one."""
        standing = self.standing
        return min(standing, key=lambda o: o.tip_z_m) if standing else None

    @property
    def refuted(self) -> list[Observation]:
        """Contacts a lower descent down their line showed were not the tip's."""
        keep = {id(o) for o in self.standing}
        return [o for o in self.seen if o.contact and id(o) not in keep]


def _headings(axes: object) -> list[float]:
    """The distinct headings (more than ``SAME_HEADING_DEG`` apart) of sticks along ``axes``."""
    out: list[float] = []
    for a in axes:  # type: ignore[attr-defined]
        h = heading_deg(np.asarray(a, float))
        if all(abs((h - g + 180.0) % 360.0 - 180.0) > SAME_HEADING_DEG for g in out):
            out.append(h)
    return out
