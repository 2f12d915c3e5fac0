"""The true force at the simulated sensor: the mock arm's true stick pose between firmware
cycles, and the contact model (hapex/sim/contact.py) evaluated there, once per DAQ element
sample (1 kHz).

Speed without a different answer: between two firmware cycles the stick moves at most a few
millimetres, so once per cycle :class:`Clearance` bounds, per world box, how close any stick
point can come to it during the poses the track can still interpolate (the box's signed
distance is 1-Lipschitz). A box that stays clear of the stick by more than the stick's radius
cannot touch it at any of those samples, and the contact model's answer for it is "no
contact" without asking; the boxes that may touch are asked at every sample exactly as before.
When no box may touch, the dome reads the stick's weight alone at the cycle's rotation, the
same number the full computation gives (the spring force is an exact zero), cached per
rotation. Where a box may touch, the least signed distance of the stick's points found
earlier (per cycle by Clearance, per sample by the contact model where it found no contact)
less how far the stick's ends have moved since bounds the distance now: clear by more than the
radius, the box is passed over without the array computation (per interval, or per sample).
Same samples, bit for bit (tests/test_sim_speed.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from math import dist

import numpy as np

from drivers.kinova.mock import MockArm
from hapex.config import Profile
from hapex.core.kinematics import ArmModel
from hapex.core.world import Box, World
from hapex.runtime.sim_box_force import (
    _S,
    BoxShape,
    _signed_distance_only,
    box_contact_force,
    box_contact_force_sd,
)
from hapex.sim.contact import (
    dome_force,
    touched_point,
    weight_base_n,
)

# Slack on the clearance bound for the rounding of interpolated points (far below a micrometre).
CLEARANCE_SLACK_M = 1e-9


class PoseTrack:
    """The mock arm's true stick pose between its firmware cycles, for the contact model.

    A firmware cycle at ``t_k`` consumes one velocity point, which acts over the coming cycle:
    the arm moves from the pose before the cycle to the one after it over ``[t_k, t_k +
    period]``. The stick's tip and sensor points are interpolated linearly on that interval
    (forward kinematics once per cycle, not per force sample); the rotation is the cycle's.
    ``version`` counts the cycles seen (what :class:`Clearance` caches on).
    """

    def __init__(self, model: ArmModel, mock: MockArm) -> None:
        self.model = model
        self.mock = mock
        self.period_s = mock.limits.cycle_period_s
        self._cycles: list[tuple[float, np.ndarray, np.ndarray, np.ndarray]] = []
        self.version = 0
        # The last pose and the joint angles it is of: at rest the same arrays serve again
        # (they are never written to), without forward kinematics.
        self._last: tuple[tuple[float, ...], tuple[np.ndarray, np.ndarray, np.ndarray]] | None
        self._last = None

    def _pose(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q_t = self.mock.true_positions_rad
        last = self._last
        if last is not None and last[0] == q_t and 0.0 not in q_t:  # (equal, and no +-0.0)
            return last[1]
        q = np.asarray(q_t)
        T_s = self.model.fk_sensor(q)
        tip = self.model.fk_tip(q)[:3, 3]
        pose = (T_s[:3, 3].copy(), tip.copy(), T_s[:3, :3].copy())
        self._last = (q_t, pose)
        return pose

    def on_cycle(self, t_s: float) -> None:
        """Right after a firmware cycle at ``t_s``."""
        if not self._cycles:
            self._cycles.append((t_s - self.period_s, *self._pose()))  # the pose before it
        self._cycles.append((t_s, *self._pose()))
        if len(self._cycles) > 3:
            del self._cycles[0]
        self.version += 1

    @property
    def ready(self) -> bool:
        """Two cycles known: :meth:`at` interpolates (before that it reads the arm itself)."""
        return len(self._cycles) >= 2

    def cycles(self) -> list[tuple[float, np.ndarray, np.ndarray, np.ndarray]]:
        return self._cycles

    def interval(self, t_s: float) -> int:
        """Index ``i`` of the interval holding ``t_s``: from cycle ``i - 1``'s pose to ``i``'s."""
        c = self._cycles
        i = len(c) - 1
        while i > 1 and t_s < c[i][0]:
            i -= 1
        return i

    def at(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(sensor point, tip point, sensor rotation) at ``t_s`` (base frame)."""
        c = self._cycles
        if len(c) < 2:
            return self._pose()
        return self.at_interval(t_s, self.interval(t_s))

    def at_interval(self, t_s: float, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c = self._cycles
        t_k, s1, p1, R1 = c[i]
        _t, s0, p0, _R = c[i - 1]
        f = min(max((t_s - t_k) / self.period_s, 0.0), 1.0)
        return s0 + f * (s1 - s0), p0 + f * (p1 - p0), R1


def _aabb_apart(lo: list[float], hi: list[float], box: Box, gap_m: float) -> bool:
    """Whether the region [lo, hi] grown by ``gap_m`` misses ``box``."""
    return any(hi[a] + gap_m < box.min_m[a] or lo[a] - gap_m > box.max_m[a] for a in range(3))


class Clearance:
    """Per track version: the world boxes that may touch the stick (the others cannot)."""

    def __init__(self, world: World, radius_m: float) -> None:
        self.world = world
        self.radius_m = radius_m
        self._version = -1
        self._near: tuple[Box, ...] = world.boxes
        self._key: tuple[tuple[bytes, bytes], ...] = ()  # the stick ends _near was computed for
        # Per box (id; the world keeps its boxes): the newest stick ends a signed distance was
        # computed at, and the least distance of the stick's points then.
        self._apart: dict[int, tuple[list[float], list[float], float]] = {}

    def near_boxes(self, track: PoseTrack) -> tuple[Box, ...]:
        if track.version != self._version:
            self._version = track.version
            cycles = track.cycles()
            # The answer is a function of the stored stick ends alone: at rest they repeat.
            key = tuple((c[1].tobytes(), c[2].tobytes()) for c in cycles)
            if key != self._key:
                self._key = key
                self._near = self._compute(cycles)
        return self._near

    def _compute(
        self, cycles: list[tuple[float, np.ndarray, np.ndarray, np.ndarray]]
    ) -> tuple[Box, ...]:
        ends = [(c[1].tolist(), c[2].tolist()) for c in cycles]
        a_ref, b_ref = ends[-1]
        pts = [p for e in ends for p in e]
        lo = [min(p[i] for p in pts) for i in range(3)]
        hi = [max(p[i] for p in pts) for i in range(3)]
        gap = self.radius_m + CLEARANCE_SLACK_M
        near = []
        reach: float | None = None
        ref_pts: np.ndarray | None = None
        memo = self._apart
        for box in self.world.boxes:
            if _aabb_apart(lo, hi, box, gap):
                continue
            if reach is None:
                # How far any stick point can be from its place at the newest pose: the
                # interpolated ends stay within the stored ones' distance, a stick point
                # between its ends.
                reach = max(max(math.dist(a, a_ref), math.dist(b, b_ref)) for a, b in ends)
            # The least distance found at earlier ends, less how far the ends moved since
            # (1-Lipschitz), already clear by more than the gap: clear now, as computed.
            m = memo.get(id(box))
            if m is not None:
                moved = max(math.dist(a_ref, m[0]), math.dist(b_ref, m[1]))
                if m[2] - moved - reach > gap + CLEARANCE_SLACK_M:
                    continue
            if ref_pts is None:
                ref = cycles[-1]
                ref_pts = ref[1] + _S * (ref[2] - ref[1])
            sd_min = float(
                _signed_distance_only(ref_pts, np.asarray(box.min_m), np.asarray(box.max_m)).min()
            )
            memo[id(box)] = (a_ref, b_ref, sd_min)
            if sd_min - reach > gap:
                continue
            near.append(box)
        return tuple(near)


def make_force_source(
    profile: Profile,
    model: ArmModel,
    mock: MockArm,
    world: World,
    track: PoseTrack | None = None,
    touches: list[tuple[float, float]] | None = None,
    touch_points: list[tuple[tuple[float, float, float], str] | None] | None = None,
) -> Callable[[float], tuple[float, float, float]]:
    """The true force at the sensor dome at time ``t_s`` from the mock arm's true pose in the
    world (between firmware cycles from ``track``); each touch's start and depth go to
    ``touches``, and where on the world the stick touched at that start
    (:func:`hapex.sim.contact.touched_point`, once per touch) to ``touch_points``, one entry
    per entry of ``touches``. The DAQ's filter is the simulated sensor's (drivers.optoforce.sim)."""
    tool = profile.tool
    weight = weight_base_n(tool.stick_mass_kg)
    k = profile.sensor.contact_stiffness_n_per_m
    radius = tool.stick_radius_m
    state = {"depth": 0.0}
    clearance = Clearance(world, radius)
    # The spring force of no contact plus the weight, as the full computation forms it.
    free_force = np.zeros(3) + weight
    # The dome's reading of the weight alone per interval index, for one track version; and
    # per rotation (the same rotation gives the same reading: at rest it repeats).
    free_cache: dict[int, tuple[float, float, float]] = {}
    free_version = [-1]
    free_by_rotation: dict[bytes, tuple[float, float, float]] = {}

    # The last answer of contact_force and what it was asked: the stick at rest against a box
    # (a contact stop, before the retract) asks the same at every sample.
    last: list[object] = [None, None]

    def contact_force(
        boxes: tuple[Box, ...], p_s: np.ndarray, tip: np.ndarray
    ) -> tuple[np.ndarray, float]:
        """hapex.sim.contact.stick_contact over ``boxes`` (the ones that may touch)."""
        key = (boxes, p_s.tobytes(), tip.tobytes())
        if key == last[0]:
            return last[1]  # type: ignore[return-value]  # (a pure function of the key)
        out = _contact_force(boxes, p_s, tip)
        last[0], last[1] = key, out
        return out

    shapes = {id(box): BoxShape(box) for box in world.boxes}  # (the world keeps its boxes)
    # Per world box: the stick's ends and its points' least signed distance to the box where
    # box_contact_force last found no contact (the distance is 1-Lipschitz: a point that moved
    # less than that distance less the radius cannot touch).
    apart: dict[int, tuple[list[float], list[float], float]] = {}
    gap = radius + CLEARANCE_SLACK_M

    def _contact_force(
        boxes: tuple[Box, ...], p_s: np.ndarray, tip: np.ndarray
    ) -> tuple[np.ndarray, float]:
        # hapex.sim.contact.box_contact per box (box_contact_force: the same numbers)
        t0 = t1 = t2 = 0.0  # np.zeros(3), added to per box as numpy adds
        depth = 0.0
        found = False
        a, b = p_s.tolist(), tip.tolist()
        for box in boxes:
            key = id(box)
            shape = shapes.get(key)
            if shape is None:  # (not a box of the world)
                c = box_contact_force(BoxShape(box), p_s, tip, radius, k)
            else:
                # Every stick point still farther from the box than the radius (it was
                # farther by more than the ends have moved since): no contact, as computed.
                m = apart.get(key)
                if m is not None and m[2] - max(dist(a, m[0]), dist(b, m[1])) > gap:
                    continue
                c, sd = box_contact_force_sd(shape, p_s, tip, a, b, radius, k)
                if sd is not None:
                    apart[key] = (a, b, sd)
            if c is None:
                continue
            f, d = c
            t0, t1, t2 = t0 + f[0], t1 + f[1], t2 + f[2]
            if not found or d > depth:
                depth = d
                found = True
        return np.array([t0, t1, t2]), depth

    # Per interval index, for one track version: whether every box that may touch is clear of
    # the stick over the whole interval by what the box's entry of ``apart`` says.
    clear_cache: dict[int, bool] = {}
    clear_version = [-1]

    def interval_clear(boxes: tuple[Box, ...], i: int) -> bool:
        """Whether no stick point of interval ``i`` can touch ``boxes``: each box's least
        distance at the ends of ``apart``, less how far the interval's ends are from those
        (the interpolated ends lie between the interval's: the farthest is at one of them),
        clear by more than the radius. Then the force is the weight alone, as computed."""
        if clear_version[0] != track.version:  # type: ignore[union-attr]
            clear_version[0] = track.version  # type: ignore[union-attr]
            clear_cache.clear()
        out = clear_cache.get(i)
        if out is not None:
            return out
        out = True
        c = track.cycles()  # type: ignore[union-attr]
        s0, p0 = c[i - 1][1].tolist(), c[i - 1][2].tolist()
        s1, p1 = c[i][1].tolist(), c[i][2].tolist()
        for box in boxes:
            m = apart.get(id(box))
            if m is None or id(box) not in shapes:
                out = False
                break
            a, b = m[0], m[1]
            moved = max(dist(s0, a), dist(s1, a), dist(p0, b), dist(p1, b))
            if not m[2] - moved > gap:
                out = False
                break
        clear_cache[i] = out
        return out

    def source(t_s: float) -> tuple[float, float, float]:
        if track is not None and track.ready:
            boxes = clearance.near_boxes(track)
            i = track.interval(t_s)
            if not boxes or interval_clear(boxes, i):
                state["depth"] = 0.0
                if free_version[0] != track.version:
                    free_version[0] = track.version
                    free_cache.clear()
                out = free_cache.get(i)
                if out is None:
                    R = track.cycles()[i][3]
                    key = R.tobytes()
                    out = free_by_rotation.get(key)
                    if out is None:
                        if len(free_by_rotation) > 64:
                            free_by_rotation.clear()
                        f = dome_force(R, free_force)
                        out = free_by_rotation[key] = (float(f[0]), float(f[1]), float(f[2]))
                    free_cache[i] = out
                return out
            p_s, tip, R_s = track.at_interval(t_s, i)
        elif track is not None:
            boxes = world.boxes
            p_s, tip, R_s = track.at(t_s)
        else:
            boxes = world.boxes
            q = np.asarray(mock.true_positions_rad)
            T_s = model.fk_sensor(q)
            p_s, tip, R_s = T_s[:3, 3], model.fk_tip(q)[:3, 3], T_s[:3, :3]
        force_base, depth = contact_force(boxes, p_s, tip)
        if touches is not None:
            if depth > 0.0 and state["depth"] <= 0.0:
                touches.append((t_s, depth))
                if touch_points is not None:
                    touch_points.append(touched_point(boxes, p_s, tip))
            elif depth > 0.0 and touches and depth > touches[-1][1]:
                touches[-1] = (touches[-1][0], depth)
        state["depth"] = depth
        f = dome_force(R_s, force_base + weight)
        return (float(f[0]), float(f[1]), float(f[2]))

    return source
