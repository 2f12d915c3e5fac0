"""How one request's descents at several stick directions settle into its answer
(:mod:`hapex.runtime.probe_directions`; what a contact proves: :mod:`hapex.core.tip_evidence`)."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import replace
from typing import TYPE_CHECKING

from hapex.core.descent import ProbeReason
from hapex.core.grid import CellState
from hapex.core.tip_evidence import SAME_LINE_M, Observation, TipEvidence
from hapex.runtime.probe_answer import ProbeAnswer

if TYPE_CHECKING:
    from hapex.runtime.probe_directions import DirectionalProber

# Answers another direction may improve on.
RETRY = (ProbeReason.NO_SAFE_DESCENT, ProbeReason.NO_SAFE_APPROACH)
# What a request's attempts add up to.
TOTALS = ("cells_explored", "contacts", "tool_path_m", "sim_time_s", "wall_time_s")


def add_totals(total: ProbeAnswer, ans: ProbeAnswer) -> None:
    """Add one attempt's cells, contacts, path and times to the request's ``total``."""
    for key in TOTALS:
        setattr(total, key, getattr(total, key) + getattr(ans, key))


def unconfirm(dp: DirectionalProber, points: Iterable[int]) -> None:
    """The descent contact points at ``points`` are not the terrain's: relabelled
    ``descent_unconfirmed`` (terrain.json takes only ``descent`` points)."""
    for i in points:
        if dp.contact_points[i].kind == "descent":
            dp.contact_points[i] = replace(dp.contact_points[i], kind="descent_unconfirmed")


def settle(
    dp: DirectionalProber,
    at_m: tuple[float, float],
    evidence: TipEvidence,
    answers: list[tuple[ProbeAnswer, Observation | None, int | None]],
) -> ProbeAnswer:
    """The request's answer from its attempts: the confirmed contact (its cell occupied,
    the contacts of the other descents relabelled ``descent_unconfirmed``), else the best
    answer without a contact, else the unconfirmed contact."""
    group = {id(o) for o in evidence.confirmed}
    agreeing = [(a, o) for a, o, _ in answers if o is not None and id(o) in group]
    kept = {id(o) for _, o in agreeing}
    unconfirm(dp, (p for _a, o, p in answers if p is not None and id(o) not in kept))
    if agreeing:
        lowest = min(agreeing, key=lambda ao: ao[1].tip_z_m)[0]
        for a, _ in agreeing:
            c = a.contact_cell
            if c is not None and dp.map.is_unknown(c):
                dp.probers[dp.current].classify(c, CellState.OCCUPIED)
        lowest.confirmed_by = [a.direction_deg for a, _ in agreeing if a.direction_deg]
        n = len(lowest.confirmed_by)
        if any(o.evident for _, o in agreeing):
            lowest.detail += "; the stick straight down, axial"
        elif n > 1:
            lowest.detail += f"; confirmed by {n} directions"
        else:
            lowest.detail += "; confirmed by the same stick shifted along its heading"
        lowest.detail += measured_where(at_m, lowest.line_m)
        return lowest
    others = [a for a, _, _ in answers if a.reason is not ProbeReason.CONTACT]
    best: ProbeAnswer | None = None
    for a in others:
        if best is None or _better(a, best):
            best = a
    cand = evidence.candidate
    if cand is not None and (best is None or best.reason in RETRY):
        a = next(a for a, o, _ in answers if o is cand)
        return ProbeAnswer(
            at_m, None, ProbeReason.UNCONFIRMED,
            f"a contact at {cand.tip_z_m:.4f} m (tip) that no second direction could check:"
            " the stick's side may have touched; the terrain here is no higher"
            + measured_where(at_m, a.line_m),
            a.column, a.contact_tip_m, lowest_m=cand.tip_z_m, line_m=a.line_m,
            direction_deg=a.direction_deg,
        )  # fmt: skip
    if best is None:
        best = ProbeAnswer(at_m, None, ProbeReason.NO_SAFE_APPROACH, "could not turn the tool")
    return best


def measured_where(at_m: tuple[float, float], line_m: tuple[float, float] | None) -> str:
    """Where the answer was measured, when not at the request's point: the descent's line,
    moved into a column near a column's edge (up to 1.3 cm; :class:`hapex.core.descent.
    Descent`)."""
    if line_m is None:
        return ""
    off = math.hypot(line_m[0] - at_m[0], line_m[1] - at_m[1])
    if off <= SAME_LINE_M:
        return ""
    return (
        f"; measured at ({line_m[0]:.4f}, {line_m[1]:.4f}), {1000 * off:.1f} mm from the"
        " request (its column's edge)"
    )


def observation(
    direction: int, ans: ProbeAnswer, lowest_m: float, axis: tuple[float, float, float]
) -> Observation | None:
    """What one descent says at the point (:class:`Observation`), or None (it never got onto
    the line)."""
    if ans.reason is ProbeReason.CONTACT and ans.contact_tip_m is not None:
        z = float(ans.contact_tip_m[2])
        return Observation(direction, z, True, ans.tip_evident, axis, ans.line_m)
    low = ans.lowest_m if ans.lowest_m is not None else lowest_m
    if math.isfinite(low):
        return Observation(direction, float(low), False, axis=axis, line_m=ans.line_m)
    return None


def _better(a: ProbeAnswer, b: ProbeAnswer) -> bool:
    """An answer with a reason beats one without; else the one that got lower."""
    if (a.reason in RETRY) != (b.reason in RETRY):
        return b.reason in RETRY
    la = a.lowest_m if a.lowest_m is not None else float("inf")
    lb = b.lowest_m if b.lowest_m is not None else float("inf")
    return la < lb
