"""Free space known finer than cells: the volumes the stick swept without a touch.

A cell is *free* when a probe's stick swept its probe line without a touch; that says nothing
of the rest of the cell, and a cell a box fills only in part is *occupied* as a whole once
touched. The descent of ``hapex probe`` may cross only known-free cells and the column's next
one, so a box filling part of a cell the stick must cross stops it above a top it could reach
(BENCHMARKS.md 6b, the partial-cell class). What the moves that felt nothing prove is finer:
this module keeps it, as a union of convex pieces, and answers whether a part of a stick's
body lies inside it.

**What one piece proves.** The stick is a cylinder of radius ``r`` around its axis, from its
root (the sensor's dome) to its tip, capped by the tip's sphere; the OptoForce reads every
force on it, wherever along it. Over one control step of a line move the tool is translated
(a line move holds the stick's direction), so its axis sweeps the parallelogram spanned by the
axis and the step's displacement: ``P = {root + a (tip - root) + b d : a, b in [0, 1]}``. If
no sample over the thresholds came over the move, nothing solid reached into the stick by
more than ``sink_m`` at any instant, so every point within ``free_radius_m`` of ``P`` is free
space (empty of obstacles), where

    free_radius_m = r - sink_m - reading_m - slack

- ``sink_m``: how deep an obstacle presses into the stick's surface unfelt: the larger
  contact threshold plus what the force's noise may hide (the vibration stays under half a
  threshold in free space, ``[sensor]``), over the contact stiffness: (4 N + 2 N) / 2000 N/m =
  3 mm in ``sim`` (box family seed 21: a tip's sphere 0.7 mm in a box top, unfelt). On the real
  tool the stiffness must be measured (``hapex/sim/contact.py`` says the sim's has no source);
  a softer tool sinks deeper and shrinks the radius. This takes the reading to follow the
  force: the DAQ's low-pass (15 Hz in ``sim``: a time constant of about 11 ms) lags a brief
  overlap, and a stick crossing an edge overlaps it for about ``2 sqrt(2 r sink_m) / v``
  (12 mm of travel: 150 ms at the probe speed, 60 ms at 0.2 m/s, 3 to 14 time constants):
  record only moves slow enough for that, or add the lag to ``sink_m``.
- ``reading_m``: how far the true stick may be from the pose the joints' readings give
  (encoder counts, backlash, the sag under the tool's weight as compensated, the estimate's
  lag). Not observable on the real arm; on the mock the loop's largest true-tip error from its
  reference over the four grid moves is 0.92 mm (BENCHMARKS.md 2a), a measurement, not a
  bound. 1.5 mm by default.
- ``slack``: the poses are recorded at control steps; between them the true motion is not
  exactly the straight translation ``P`` assumes (the direction drifts by the tracking error,
  the path bends within a step: ``step_curve_m``, 0.1 mm), and consecutive steps are merged
  into one piece while their tips stay near one chord and their axes near their mean: the
  piece's own slack is the farthest either strays (``merge_m`` at most, 0.1 mm).

In ``sim`` that leaves 6 - 3 - 1.5 - 0.1 = 1.4 mm, less each piece's slack: a piece is a slab
under 3 mm thick in the plane of the stick and its motion. The union is sound (every point in
it is free) by the argument above applied to each piece; it is never kind: a move with a
contact adds nothing, and a piece whose radius is not positive adds nothing.

**What it can and cannot cover** (tests/test_free_sweeps.py). A descent's stick is a capsule
of radius ``r`` (12 mm across, more with its clearance), where one piece is under 3 mm thick:
no single sweep covers a part of the descent's body. Sweeps offset across their slabs by less
than two free radii less a voxel's diagonal (1.9 mm in ``sim``) together do: a fan of moves
across a part-filled cell every millimetre or two, or the stick stepped sideways beside the
descent's line. The grid's probes are a cell (6 to 10 cm) apart: on their own they cover
nothing the descent needs in a part-filled cell, so the class needs moves made to fill it.

**Wired in** (eleventh session; :mod:`hapex.runtime.prober_fan`): the prober records its
contactless probe and transit moves (the measured joints per control step), sweeps a fan beside
a leg whose stick alone wants cells the map does not know free, and :func:`covered_leg` lets
the leg on down as far as its stick, grown by ``DESCENT_MARGIN_M`` and half a test step, is
covered where it crosses them.

**Where it stops.** The grown stick's rim below its axis, inside such a cell, is proved free
only by sweeps at the same direction whose tips went lower than the descent's by the rim's
reach over ``cos(pitch)`` ((6 + 2 + 1) mm / cos 30 = 10.4 mm; asserted in
tests/test_free_sweeps.py): where the part-filled cell lies beside the stick down to a box top,
a fan stopped by that top cannot bring the descent's tip onto it (box family seed 20: the
fan's sweeps all touched the top, 1.7 mm from the truth; the descent's tip still stopped 1.5
cm over it). It gains where the stick crosses the cell above and leaves it lower down.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

# A voxel of the coverage test: small against the pieces' thickness (2 free radii).
VOXEL_M = 0.0005


@dataclass(frozen=True)
class FreeMargins:
    """What shrinks a piece's free radius below the stick's (see the module doc)."""

    stick_radius_m: float
    sink_m: float
    reading_m: float = 0.0015
    step_curve_m: float = 0.0001

    @classmethod
    def from_thresholds(
        cls,
        stick_radius_m: float,
        lateral_threshold_n: float,
        axial_threshold_n: float,
        stiffness_n_per_m: float,
        noise_fraction: float = 0.5,
        reading_m: float = 0.0015,
    ) -> FreeMargins:
        """``sink_m`` from the contact thresholds, the noise (a fraction of a threshold) and
        the contact stiffness."""
        worst_n = max(lateral_threshold_n, axial_threshold_n) * (1.0 + noise_fraction)
        return cls(stick_radius_m, worst_n / stiffness_n_per_m, reading_m)

    @property
    def free_radius_m(self) -> float:
        return self.stick_radius_m - self.sink_m - self.reading_m - self.step_curve_m


def parallelogram_distance(
    points: np.ndarray, o: np.ndarray, u: np.ndarray, v: np.ndarray
) -> np.ndarray:
    """Distance (m) from each of ``points`` (N x 3) to the parallelogram ``o + a u + b v``,
    ``a, b`` in [0, 1] (a segment when ``u`` and ``v`` are parallel or one is zero)."""
    p = np.atleast_2d(np.asarray(points, float)) - o
    uu, vv, uv = float(u @ u), float(v @ v), float(u @ v)
    det = uu * vv - uv * uv
    best = np.full(len(p), np.inf)
    if det > 1e-12 * max(uu * vv, 1e-30):
        pu, pv = p @ u, p @ v
        a = (vv * pu - uv * pv) / det
        b = (uu * pv - uv * pu) / det
        inside = (a >= 0) & (a <= 1) & (b >= 0) & (b <= 1)
        foot = np.outer(a, u) + np.outer(b, v)
        best = np.where(inside, np.linalg.norm(p - foot, axis=1), best)
    for s0, s1 in ((0 * u, u), (v, u + v), (0 * u, v), (u, u + v)):
        best = np.minimum(best, _segment_distance(p, s0, s1))
    return best


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    n = float(ab @ ab)
    t = np.zeros(len(p)) if n < 1e-18 else np.clip((p - a) @ ab / n, 0.0, 1.0)
    return np.linalg.norm(p - (a + np.outer(t, ab)), axis=1)


@dataclass(frozen=True)
class Piece:
    """The axis of the stick at one pose, moved by ``d_m``; free within ``radius_m``."""

    root_m: tuple[float, float, float]
    tip_m: tuple[float, float, float]
    d_m: tuple[float, float, float]
    radius_m: float

    def distance_m(self, points: np.ndarray) -> np.ndarray:
        o, tip, d = np.asarray(self.root_m), np.asarray(self.tip_m), np.asarray(self.d_m)
        return parallelogram_distance(points, o, tip - o, d)

    def box(self) -> tuple[np.ndarray, np.ndarray]:
        o, tip, d = np.asarray(self.root_m), np.asarray(self.tip_m), np.asarray(self.d_m)
        pts = np.array([o, tip, o + d, tip + d])
        return pts.min(axis=0) - self.radius_m, pts.max(axis=0) + self.radius_m


class FreeSweeps:
    """The union of the pieces the stick swept without a touch (see the module doc)."""

    def __init__(self, margins: FreeMargins, merge_m: float = 0.0001) -> None:
        self.margins = margins
        self.merge_m = merge_m
        self.pieces: list[Piece] = []
        # The pieces' boxes (kept up to date by _near_pieces).
        self._boxes: list[tuple[np.ndarray, np.ndarray]] = []
        self._lo = np.zeros((0, 3))
        self._hi = np.zeros((0, 3))

    def add_move(self, roots_m: np.ndarray, tips_m: np.ndarray) -> int:
        """One line move that felt nothing, as the stick's poses at its control steps
        (``roots_m``, ``tips_m``: N x 3, in order); the pieces added. Consecutive steps
        merge into one piece while their tips stay within ``merge_m`` of one straight line
        and their axes within ``merge_m`` of their mean (that slack is taken off the piece's
        radius); a piece whose radius is not positive is not added."""
        roots, tips = np.asarray(roots_m, float), np.asarray(tips_m, float)
        axes = tips - roots
        added, k0, n = 0, 0, len(tips)
        while k0 < n - 1:
            k = k0 + 1
            best = _piece(tips, axes, k0, k)
            while k + 1 < n:
                nxt = _piece(tips, axes, k0, k + 1)
                if nxt[1] > self.merge_m:
                    break
                best, k = nxt, k + 1
            piece, slack = best
            r = self.margins.free_radius_m - slack
            if r > 0.0:
                self.pieces.append(Piece(piece.root_m, piece.tip_m, piece.d_m, r))
                added += 1
            k0 = k
        return added

    def covers_points(self, points: np.ndarray) -> np.ndarray:
        """Whether each point (N x 3) lies inside some piece."""
        pts = np.atleast_2d(np.asarray(points, float))
        out = np.zeros(len(pts), bool)
        for pc in self.pieces:
            lo, hi = pc.box()
            near = ~out & np.all(pts >= lo, axis=1) & np.all(pts <= hi, axis=1)
            if near.any():
                out[near] = pc.distance_m(pts[near]) <= pc.radius_m
        return out

    def covers_box(self, lo_m: np.ndarray, hi_m: np.ndarray) -> bool:
        """Whether the axis-aligned box lies inside ONE piece (its eight corners do: a piece
        is convex)."""
        lo, hi = np.asarray(lo_m, float), np.asarray(hi_m, float)
        corners = np.array([[(lo, hi)[i >> k & 1][k] for k in range(3)] for i in range(8)])
        for pc in self.pieces:
            plo, phi = pc.box()
            inside = np.all(lo >= plo) and np.all(hi <= phi)
            if inside and np.all(pc.distance_m(corners) <= pc.radius_m):
                return True
        return False

    def covers_capsule(
        self,
        a_m: np.ndarray,
        b_m: np.ndarray,
        radius_m: float,
        region_lo_m: np.ndarray,
        region_hi_m: np.ndarray,
        voxel_m: float = VOXEL_M,
    ) -> bool:
        """Whether the part of the capsule (axis ``a_m``-``b_m``, ``radius_m``) inside the
        region (an axis-aligned box: a cell not known free) is free space: every voxel of the
        region that may meet the capsule lies inside one piece. Sound (a voxel is taken as
        meeting the capsule when its centre is within the radius and its half-diagonal of the
        axis); True when the capsule misses the region."""
        a, b = np.asarray(a_m, float), np.asarray(b_m, float)
        lo = np.maximum(np.asarray(region_lo_m, float), np.minimum(a, b) - radius_m)
        hi = np.minimum(np.asarray(region_hi_m, float), np.maximum(a, b) + radius_m)
        if np.any(hi <= lo):
            return True
        axes = [np.arange(lo[k], hi[k], voxel_m) for k in range(3)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        half = 0.5 * np.sqrt(3.0) * voxel_m
        centres = np.minimum(grid + 0.5 * voxel_m, hi)
        meets = _segment_distance(centres - a, 0 * a, b - a) <= radius_m + half
        todo = grid[meets]
        if len(todo) == 0:
            return True
        # Only the pieces whose boxes hold some of these voxels, each against the voxels in
        # its box (found by x through the voxels sorted by x).
        todo = todo[np.argsort(todo[:, 0], kind="stable")]
        xs = todo[:, 0]
        vlo, vhi = todo.min(axis=0), todo.max(axis=0) + voxel_m
        ok = np.zeros(len(todo), bool)
        offsets = np.array([[(i >> k) & 1 for k in range(3)] for i in range(8)], float) * voxel_m
        for k in self._near_pieces(vlo, vhi):
            pc = self.pieces[k]
            plo, phi = self._lo[k], self._hi[k]
            i0 = int(np.searchsorted(xs, plo[0], "left"))
            i1 = int(np.searchsorted(xs, phi[0] - voxel_m, "right"))
            if i1 <= i0:
                continue
            sub = todo[i0:i1]
            cand = ~ok[i0:i1] & np.all(sub >= plo, axis=1) & np.all(sub + voxel_m <= phi, axis=1)
            if not cand.any():
                continue
            corners = (sub[cand][:, None, :] + offsets[None, :, :]).reshape(-1, 3)
            inside = (pc.distance_m(corners) <= pc.radius_m).reshape(-1, 8).all(axis=1)
            idx = i0 + np.flatnonzero(cand)
            ok[idx[inside]] = True
            if ok.all():
                return True
        return bool(ok.all())

    def _near_pieces(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """The indices of the pieces whose boxes meet the box ``lo``-``hi``."""
        if len(self._boxes) != len(self.pieces):
            new = [pc.box() for pc in self.pieces[len(self._boxes) :]]
            self._boxes += new
            self._lo = np.vstack([self._lo, np.array([b[0] for b in new]).reshape(-1, 3)])
            self._hi = np.vstack([self._hi, np.array([b[1] for b in new]).reshape(-1, 3)])
        if not self.pieces:
            return np.zeros(0, int)
        meet = np.all(self._lo <= hi, axis=1) & np.all(self._hi >= lo, axis=1)
        return np.flatnonzero(meet)


def _piece(tips: np.ndarray, axes: np.ndarray, k0: int, k1: int) -> tuple[Piece, float]:
    """The piece of steps ``k0`` to ``k1`` (radius 0: set by the caller) and its slack:
    anchored on the tips' chord, the stick along their mean axis; the slack is the farthest
    a tip strays from the chord plus the farthest an axis strays from the mean (the stick
    at any instant lies along tip(t) - s axis(t), s in [0, 1])."""
    seg_tips, seg_axes = tips[k0 : k1 + 1], axes[k0 : k1 + 1]
    mean = seg_axes.mean(axis=0)
    d = tips[k1] - tips[k0]
    off = float(_segment_distance(seg_tips - tips[k0], 0 * d, d).max())
    turn = float(np.linalg.norm(seg_axes - mean, axis=1).max())
    return Piece(_t(tips[k0] - mean), _t(tips[k0]), _t(d), 0.0), off + turn


def _t(v: np.ndarray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


# -- the descent across a part-filled cell (issue 15, the partial-cell class) -----------------

# How far the descent's true stick may be from its planned pose: the tracking error (the
# measured stick from its reference) and the reading error (the true stick from the measured):
# assumed (on the mock the largest true-tip error from the reference over the four grid moves
# is 0.92 mm, BENCHMARKS.md 2a; not observable on the real arm).
DESCENT_MARGIN_M = 0.002
# The step of the coverage test along a leg: the stick between two steps lies within half a
# step of one of them, which is added to the radius tested.
COVER_STEP_M = 0.002


@dataclass(frozen=True)
class CoveredLeg:
    """How far down a leg the stick may go with the sweeps' coverage (see :func:`covered_leg`).

    ``point_m``: the furthest tip position up to which every step is allowed (None: not even
    the first); ``crossed``: the cells not allowed by the map that the stick crosses there,
    covered; ``wanted``: the cells only the stick meets, not covered, along the leg as far as
    ``bottom_m`` (the last step before one that no coverage can pass: another part of the arm
    in a cell not allowed, the robot body, no IK)."""

    point_m: tuple[float, float, float] | None
    crossed: frozenset[tuple[int, int, int]]
    wanted: frozenset[tuple[int, int, int]]
    bottom_m: tuple[float, float, float] | None


def covered_leg(
    model: object,
    scene: object,
    grid: object,
    q_start: np.ndarray,
    p_to: np.ndarray,
    may: object,
    free: FreeSweeps,
    stick_name: str = "tool_stick",
    margin_m: float = DESCENT_MARGIN_M,
    step_m: float = COVER_STEP_M,
) -> CoveredLeg:
    """The tip's straight move from ``q_start`` to ``p_to`` (IK every ``step_m``, as
    :func:`hapex.core.sweep.sweep_line`) against ``scene`` (every cell an obstacle): a step is
    allowed when every cell a capsule meets is one ``may(cell)`` allows, or, for the stick
    alone, one whose part inside it, the stick's capsule grown by ``margin_m`` and half a step,
    ``free`` covers (:meth:`FreeSweeps.covers_capsule`). So the stick crosses only space the
    map knows free, the leg's open cell, or the sweeps proved free; every other part keeps
    to the map's."""
    from hapex.core.collision import BODY

    m: Any = model
    g: Any = grid
    p_from = np.asarray(m.fk_tip(q_start)[:3, 3], float)
    p_to = np.asarray(p_to, float)
    n = max(1, int(np.ceil(float(np.linalg.norm(p_to - p_from)) / step_m)))
    q = np.asarray(q_start, float)
    s = g.cell_size_m
    grow = margin_m + 0.5 * step_m
    point: tuple[float, float, float] | None = None
    bottom: tuple[float, float, float] | None = None
    crossed: set[tuple[int, int, int]] = set()
    wanted: set[tuple[int, int, int]] = set()
    allowed = True
    for i in range(n + 1):
        p = p_from + (i / n) * (p_to - p_from)
        if i > 0:
            ik = m.ik_tip(p, q)
            if not ik.converged or float(np.max(np.abs(m.joint_delta(q, ik.q)))) > 0.15:
                break
            q = ik.q
        caps = m.collision_capsules(q)
        report = scene.check_open(caps, ())  # type: ignore[attr-defined]
        stick = next(c for c in caps if c.name == stick_name)
        hard, here_cross, here_want = False, set(), set()
        for hit in report.hits:
            c = hit.obstacle
            if c == BODY or (hit.capsule != stick_name and not may(c)):  # type: ignore[operator]
                hard = True
                break
            if may(c):  # type: ignore[operator]
                continue
            lo = np.asarray(g.center_m(c)) - s / 2
            if free.covers_capsule(stick.a_m, stick.b_m, stick.radius_m + grow, lo, lo + s):
                here_cross.add(c)
            else:
                here_want.add(c)
        if hard:
            break
        t = (float(p[0]), float(p[1]), float(p[2]))
        bottom = t
        wanted |= here_want
        if allowed and not here_want:
            point = t
            crossed |= here_cross
        else:
            allowed = False
    return CoveredLeg(point, frozenset(crossed), frozenset(wanted), bottom)


def fan_offsets_m(
    need_lo_m: float, need_hi_m: float, free_radius_m: float, voxel_m: float = VOXEL_M
) -> list[float]:
    """Offsets (m, across the stick and its motion) of parallel sweeps whose slabs together
    cover the band ``[need_lo_m, need_hi_m]``: slabs ``free_radius_m`` either side of each,
    less a voxel's half-diagonal (a voxel counts only inside one piece), overlapping; nearest
    zero first. Empty when the free radius cannot cover a voxel."""
    half = free_radius_m - 0.5 * np.sqrt(3.0) * voxel_m
    if half <= 0.0 or need_hi_m < need_lo_m:
        return []
    width = need_hi_m - need_lo_m - 2.0 * half
    if width <= 0.0:
        return [0.5 * (need_lo_m + need_hi_m)]
    k = int(np.ceil(width / (1.9 * half))) + 1
    out = [need_lo_m + half + j * width / (k - 1) for j in range(k)]
    return sorted(out, key=abs)
