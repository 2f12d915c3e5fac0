"""The last-resort probe: the stick, and only the stick, may cross cells not known yet.

A probe normally opens only its target cell to the stick: everything else it sweeps (stick,
sensor, handle, hand, arm, the whole move) lies in known-free cells. That rule leaves cycles
unexplored: under a table, the cells between the legs are each probe-able only once a
neighbour is known free, and every neighbour only once they are (the stick, 30 cm long, trails
through the cells behind its tip's target). With full knowledge each is probe-able; learning
them needs a probe that lets the stick through a cell not known yet.

The mission allows it: nothing *but the stick* may enter space not yet known free, and a touch
anywhere on it stops the arm and backs it out along the way it came (known free). What such a
probe can conclude:

- the tip reached the target's centre without a contact: the target is free, exactly as for any
  probe (the thesis's criterion); the unknown cells the stick crossed stay unknown (it crossed
  part of each, which proves nothing about the rest);
- a contact: a 3-axis sensor cannot say where along the stick it is. Everything but the stick
  is in known-free cells, so, as for every probe, what it touched lies on the stick: within the
  stick's capsule where the arm came to rest after the stop (:func:`contact_candidates`: the
  measured joints at rest, the capsule grown by :data:`CONTACT_MARGIN_M`). The cells not known
  free that capsule overlaps are the **candidates**: mostly opened cells (target and crossed
  cells), but also a known obstacle's cell the stick rests against, or an unknown cell the
  margin reaches. One, unknown: it is occupied (the contact is placed there, as an ordinary
  probe places its contact in its target). Several, none of them known occupied: the set is
  kept with the map (:class:`hapex.core.map.ContactCandidates`, journaled, saved, resumed);
  once all but one are found free the last is occupied. Otherwise (a known occupied cell among
  them explains the contact, or there is no candidate at all): placed nowhere
  (:data:`AMBIGUOUS`) and its crossed cells are not crossed again. The line is not asked again.
  The unknown cells of an open set are not crossed by a later through probe (each would likely
  meet the same thing), but for the target of the probe that made it: a through probe's target
  is often free, the cell behind an obstacle in a crossed cell (on the benchmark world making
  it uncrossable too cost (3, 2, 5) and (5, 2, 5), as it did the eighth session's suspects).
  Any probe may still find a candidate free as its *target* (an ordinary probe, or a through
  probe whose crossing does not include it), which is what resolves the set.

**Why the placement is sound** (never against the truth). The capsule at rest holds a point of
what was touched: the arm stops while the stick still presses on it (the force that tripped the
stop is a spring's, growing while the stick moves on into it), and the stick moved only along
the probe line, its axis fixed. The measured pose differs from the true one by the arm's
tracking error at rest, under :data:`CONTACT_MARGIN_M` (the simulated calibrated arm's true
stick was within 0.69 mm of the measured one at the through contacts measured, BENCHMARKS 3a
ninth session), so the grown capsule contains the true one. Every cell it overlaps that is not
known free is a candidate (a known obstacle's included: the stick may rest against a pillar it
was let pass by a millimetre, and that explains the contact). Space outside the grid is taken as
free, as by every probe (the stick's body may lie outside the grid behind the near face or above
the top). So the touched point is in a candidate, *if* known-free cells hold nothing: the
assumption every ordinary probe makes when it places its contact in its target with its stick
lying across known-free cells. A cell is free when a probe's tip reached its centre without a
touch (the thesis's criterion); a sliver of an obstacle in a corner of it that the probe's stick
never swept (a box face a millimetre inside the cell's edge) makes that assumption false, here
and for every ordinary probe alike: the set would then name a free candidate occupied. The map
keeps such a case visible: a set whose every cell was found free
(:meth:`hapex.core.map.ExplorationMap.refuted_candidates`) is reported, not resolved.

Only the stick's own capsule is let through: a line whose sensor, handle or arm would meet a
cell not known free is refused as before. A cell known occupied, out of reach or blocked is
never opened, nor one with no known-free face neighbour (:func:`openable`). Pure and
synchronous.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Sequence

import numpy as np

from hapex.core.approach import check_line
from hapex.core.collision import CollisionScene
from hapex.core.grid import GridSpec, Index
from hapex.core.probe_options import DirectionTable, ProbeRule, pose_clear

#: What a contact on a through probe tells the map when its stick at rest overlaps no opened cell.
AMBIGUOUS = "contact on a probe whose stick crossed cells not known yet: not placed"

#: How much the stick's capsule at rest is grown to find the candidates of a through probe's
#: contact (the radius is the capsule's own; the overtravel is in the pose at rest): the error
#: of the measured stick pose at rest against the true one, at most 0.69 mm at the through
#: contacts measured on the calibrated simulated arm (BENCHMARKS 3a, ninth session), with a
#: factor of two. Larger only adds candidates (an unknown cell the grown capsule reaches and the
#: true one does not is one more to find free, and no through probe crosses it meanwhile);
#: smaller could leave out the cell the contact is in.
CONTACT_MARGIN_M = 0.0015

#: Spacing of the points :func:`capsule_cells` and :func:`first_contact_m` sample.
SAMPLE_M = 0.0005

#: Rounds of opening the cells a line meets before giving up (each round opens what the last
#: check met; a stick crosses at most a handful of cells).
MAX_ROUNDS = 8

# Lines already decided: (direction, target, launch) -> the through cells found, or None once a
# probe of that line ended on a contact (ambiguous: never asked again, :func:`forget`).
ThroughCache = dict[tuple[int, Index, Index], frozenset[Index] | None]


def _box_distance(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Distance from each point (last axis 3) to the box ``lo``-``hi`` (0 inside)."""
    d = np.maximum(np.maximum(lo - points, points - hi), 0.0)
    return np.asarray(np.linalg.norm(d, axis=-1))


def _segment_points(a_m: np.ndarray, b_m: np.ndarray) -> np.ndarray:
    a, b = np.asarray(a_m, dtype=float), np.asarray(b_m, dtype=float)
    n = max(2, int(np.ceil(float(np.linalg.norm(b - a)) / SAMPLE_M)) + 1)
    return np.asarray(a + np.linspace(0.0, 1.0, n)[:, None] * (b - a))


def capsule_cells(
    grid: GridSpec,
    a_m: Sequence[float] | np.ndarray,
    b_m: Sequence[float] | np.ndarray,
    radius_m: float,
    among: Iterable[Index],
) -> frozenset[Index]:
    """The cells of ``among`` the capsule (axis ``a_m``-``b_m``, ``radius_m``) overlaps or
    touches. Its axis is sampled every :data:`SAMPLE_M`; a cell within half of that more of
    a sample counts, so no cell the capsule meets is left out."""
    pts = _segment_points(np.asarray(a_m), np.asarray(b_m))
    reach_m = radius_m + SAMPLE_M / 2
    box_lo, box_hi = pts.min(axis=0) - reach_m, pts.max(axis=0) + reach_m
    out = []
    for c in among:
        lo, hi = (np.asarray(v, dtype=float) for v in grid.cell_bounds_m(c))
        if np.any(lo > box_hi) or np.any(hi < box_lo):
            continue
        if float(_box_distance(pts, lo, hi).min()) <= reach_m:
            out.append(c)
    return frozenset(out)


def first_contact_m(
    boxes: Sequence[tuple[Sequence[float], Sequence[float]]],
    a_m: np.ndarray,
    b_m: np.ndarray,
    radius_m: float,
    move_m: np.ndarray,
) -> float | None:
    """How far the stick capsule (``a_m``-``b_m``, ``radius_m``) moves along ``move_m`` (its
    whole travel, the axis fixed) before it first meets one of ``boxes`` ((min, max) corners);
    None when it meets none (ground truth: the oracles, never the runtime)."""
    move = np.asarray(move_m, dtype=float)
    dist = float(np.linalg.norm(move))
    pts = _segment_points(a_m, b_m)
    n = max(1, int(np.ceil(dist / SAMPLE_M)))
    steps = np.linspace(0.0, 1.0, n + 1)
    swept = pts[None, :, :] + steps[:, None, None] * move[None, None, :]  # (steps, points, 3)
    first: int | None = None
    for lo, hi in boxes:
        d = _box_distance(swept, np.asarray(lo, dtype=float), np.asarray(hi, dtype=float))
        hit = np.nonzero(d.min(axis=1) < radius_m)[0]
        if hit.size and (first is None or int(hit[0]) < first):
            first = int(hit[0])
    return None if first is None else float(steps[first]) * dist


def contact_candidates(
    grid: GridSpec,
    stick: Sequence[tuple[np.ndarray, np.ndarray, float]],
    not_free: Iterable[Index],
    margin_m: float = CONTACT_MARGIN_M,
) -> frozenset[Index]:
    """The cells not known free (``not_free``: the opened cells, the target and those crossed,
    and every other cell not known free) the stick's capsules (``(a_m, b_m, radius_m)`` each,
    where the stick rests after the stop) overlap, each grown by ``margin_m``: the cells the
    touched point may be in (see the module)."""
    cells = list(not_free)
    out: frozenset[Index] = frozenset()
    for a, b, r in stick:
        out |= capsule_cells(grid, a, b, r + margin_m, cells)
    return out


def openable(
    grid: GridSpec,
    unknown: Collection[Index],
    free: Collection[Index],
    suspect: Collection[Index] = (),
) -> frozenset[Index]:
    """The unknown cells a through probe may let its stick cross: those with a known-free face
    neighbour (a cell walled in by occupied and unknown cells is most likely an obstacle's
    inside; a pocket of free space the probes could not reach borders space they did), and
    none a through probe's stick crossed when it met something (``suspect``: it is in one of
    them or in that probe's target, which one is not known; the target is not excluded: it is
    often free, a cell behind an obstacle whose probe crossed the obstacle)."""
    return frozenset(
        c for c in unknown if c not in suspect and any(n in free for n in grid.neighbours6(c))
    )


def through_cells(
    table: DirectionTable,
    scene: CollisionScene | None,
    q_launch: np.ndarray,
    target_m: np.ndarray,
    target: Index,
    unknown: Collection[Index],
) -> frozenset[Index] | None:
    """The unknown cells (besides ``target``) the stick must cross on the straight probe line
    from ``q_launch`` to ``target_m`` when nothing else may; None when the line is refused for
    another reason (another part in a cell not known free, a known obstacle, reach, a joint
    jump, a singularity) or needs no through cell at all."""
    opened: set[Index] = set()
    for _ in range(MAX_ROUNDS):
        chk = check_line(table.model, scene, q_launch, target_m, frozenset({target, *opened}))
        if chk.ok:
            return frozenset(opened) if opened else None
        new = chk.blocking - opened - {target}
        if not new or any(c not in unknown for c in new):
            return None
        opened |= new
    return None


def find_probe_through(
    table: DirectionTable,
    scene: CollisionScene | None,
    grid: GridSpec,
    free: Collection[Index],
    unknown: Collection[Index],
    target: Index,
    rule: ProbeRule,
    key: int,
    cache: ThroughCache | None = None,
) -> tuple[Index, frozenset[Index]] | None:
    """A launch (a known-free face neighbour, its pose clear) and the unknown cells its stick
    crosses for a through probe of ``target`` at this direction; None if there is none.
    ``key`` names the direction in ``cache``. A cached through set is used again only while
    all its cells are still unknown."""
    reach = table.reach
    if not reach.is_in_reach(target):
        return None
    center = np.asarray(grid.center_m(target), dtype=float)
    for n in grid.neighbours6(target):
        if n not in free or not reach.is_in_reach(n):
            continue
        if not rule.allows(table.axis, center - np.asarray(grid.center_m(n), dtype=float)):
            continue
        q_n = np.asarray(reach.q_of(n), dtype=float)
        if scene is not None and not pose_clear(scene, table.model, q_n):
            continue  # the arm cannot be there (as for any probe: find_probe)
        ck = (key, target, n)
        if cache is not None and ck in cache:
            got = cache[ck]
            if got is None:
                continue
            if all(c in unknown for c in got):
                return n, got
        cells = through_cells(table, scene, q_n, center, target, unknown)
        if cells is not None:
            # Only a found set is kept: a refusal may not hold once more is known (a cell
            # becomes openable when a neighbour is found free).
            if cache is not None:
                cache[ck] = cells
            return n, cells
    return None


def probeable_through(
    tables: Sequence[DirectionTable],
    scene: CollisionScene | None,
    grid: GridSpec,
    free: Collection[Index],
    unknown: Collection[Index],
    targets: Iterable[Index],
    rule: ProbeRule,
    first_only: bool = False,
    cache: ThroughCache | None = None,
    keys: Sequence[int] | None = None,
) -> dict[Index, tuple[int, Index, frozenset[Index]]]:
    """Every target with a through probe: ``{target: (table index, launch, through cells)}``
    (the first table in order that has one). ``keys`` name the tables in ``cache`` (their
    indices by default)."""
    names = list(keys) if keys is not None else list(range(len(tables)))
    out: dict[Index, tuple[int, Index, frozenset[Index]]] = {}
    for t in targets:
        for k, table in enumerate(tables):
            hit = find_probe_through(table, scene, grid, free, unknown, t, rule, names[k], cache)
            if hit is not None:
                out[t] = (k, hit[0], hit[1])
                break
        if first_only and out:
            break
    return out


def forget(cache: ThroughCache, key: int, target: Index, launch: Index) -> None:
    """Never ask this line again (its probe ended on an ambiguous contact)."""
    cache[(key, target, launch)] = None
