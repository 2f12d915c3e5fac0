"""Free space known finer than cells (hapex.core.free_sweeps): what a move that felt nothing
proves, checked against the simulated rig's contact model, and what it can cover."""

from __future__ import annotations

import numpy as np
import pytest

from hapex.core.free_sweeps import FreeMargins, FreeSweeps, parallelogram_distance
from hapex.core.world import Box, World
from hapex.sim.contact import stick_contact
from tests.simrig import profile

STICK_M = 0.30


def _axis(pitch_deg: float, yaw_deg: float) -> np.ndarray:
    p, y = np.radians(pitch_deg), np.radians(yaw_deg)
    return np.array([np.cos(p) * np.cos(y), np.cos(p) * np.sin(y), -np.sin(p)])


def _move(tip0: np.ndarray, tip1: np.ndarray, axis: np.ndarray, steps: int = 40):
    """The stick's poses (roots, tips) along a straight move of its tip, direction held."""
    t = np.linspace(0.0, 1.0, steps + 1)[:, None]
    tips = tip0 + t * (tip1 - tip0)
    return tips - STICK_M * axis, tips


def test_the_free_radius_is_the_sticks_less_what_sinks_in_unfelt() -> None:
    prof = profile()
    m = FreeMargins.from_thresholds(
        prof.tool.stick_radius_m,
        prof.contact.lateral_threshold_n,
        prof.contact.axial_threshold_n,
        prof.sensor.contact_stiffness_n_per_m,
    )
    # sim: 6 mm stick, (4 N + half of it as noise) / 2000 N/m = 3 mm, 1.5 mm reading, 0.1 mm
    assert m.sink_m == pytest.approx(0.003)
    assert m.free_radius_m == pytest.approx(0.0014)
    assert FreeMargins(0.006, 0.005).free_radius_m < 0  # a soft tool: nothing is known


def test_the_distance_to_a_parallelogram_and_to_a_segment() -> None:
    o, u, v = np.zeros(3), np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
    pts = np.array([[0.5, 0.5, 0.2], [1.5, 0.5, 0.0], [2.0, 2.0, 0.0], [0.5, -1.0, 0.0]])
    assert parallelogram_distance(pts, o, u, v) == pytest.approx([0.2, 0.5, 2**0.5, 1.0])
    # a move along the axis sweeps a segment only
    d = parallelogram_distance(np.array([[1.5, 0.3, 0.0], [3.0, 0, 0]]), o, u, 0.5 * u)
    assert d == pytest.approx([0.3, 1.5])


@pytest.mark.parametrize("gap_mm", [-1.2, -0.9, -0.5, 0.0, 0.5, 2.0])
def test_nothing_a_stick_passed_unfelt_lies_in_what_it_proves_free(gap_mm: float) -> None:
    """The stick's side passed along a box's top edge ``gap_mm`` over it (below zero: pressed
    into it), on the simulated rig's contact model. Where the force stayed under the lateral
    threshold the move counts as felt-nothing; then no point of the box lies in the volume it
    proves free. With no sink allowed (a kinder margin) the pressed moves would claim part of
    the box: the margin is what makes it sound."""
    prof = profile()
    k = prof.sensor.contact_stiffness_n_per_m
    r = prof.tool.stick_radius_m
    box = Box((0.70, -0.10, -0.40), (0.80, 0.10, 0.05), "b")
    world = World("edge", (box,))
    axis = _axis(0.0, 90.0)  # level, pointing +y: its side along the box's top, across x
    z = 0.05 + r + gap_mm / 1000.0
    roots, tips = _move(np.array([0.69, -0.05, z]), np.array([0.76, -0.05, z]), axis)
    forces = [
        float(np.linalg.norm(stick_contact(world, a, b, r, k).force_base_n))
        for a, b in zip(roots, tips, strict=True)
    ]
    felt = max(forces) > prof.contact.lateral_threshold_n
    xs, ys = np.meshgrid(np.linspace(0.70, 0.76, 61), np.linspace(-0.35, -0.05, 61))
    top = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, 0.05)])
    sound = FreeSweeps(FreeMargins.from_thresholds(r, 2.0, 4.0, k))
    kind = FreeSweeps(FreeMargins(r, 0.0, 0.0, 0.0))
    if not felt:
        assert sound.add_move(roots, tips) > 0
        kind.add_move(roots, tips)
    assert not sound.covers_points(top).any()
    if gap_mm < 0 and not felt:
        assert kind.covers_points(top).any()  # the test can fail: a margin too small shows
    if gap_mm >= 0.5:
        above = top + np.array([0.0, 0.0, r + gap_mm / 1000.0])  # on the stick's axis
        assert sound.covers_points(above).all()


def test_one_sweep_cannot_cover_a_descents_stick_and_a_fan_of_them_can() -> None:
    """A stick at 30 down, 30 left moved 4 cm sideways proves a slab 2 free radii thick, thinner
    than the stick: the same stick lowered into that space is not covered by it. Sweeps offset
    across the slab every millimetre (a fan across a part-filled cell) together cover it."""
    margins = FreeMargins.from_thresholds(0.006, 2.0, 4.0, 2000.0)
    axis = _axis(30.0, 30.0)
    side = np.array([0.0, 1.0, 0.0])
    normal = np.cross(axis, side)
    normal /= np.linalg.norm(normal)
    tip = np.array([0.75, 0.0, 0.05])
    # inside the swept band, on its mid-plane, its tip's sphere within the sticks' length
    descent_tip = tip + 0.02 * side - 0.01 * axis
    region_lo, region_hi = descent_tip - 0.02, descent_tip + np.array([0.02, 0.02, 0.005])
    one = FreeSweeps(margins)
    one.add_move(*_move(tip - 0.0 * side, tip + 0.04 * side, axis))
    a, b = descent_tip - 0.1 * axis, descent_tip
    assert one.covers_points(np.array([descent_tip])).all()  # its axis is inside
    assert not one.covers_capsule(a, b, 0.006, region_lo, region_hi)
    fan = FreeSweeps(margins)
    for off_mm in np.arange(-9.0, 9.01, 1.0):
        t0 = tip + off_mm / 1000.0 * normal
        fan.add_move(*_move(t0, t0 + 0.04 * side, axis))
    assert fan.covers_capsule(a, b, 0.006, region_lo, region_hi)
    assert not fan.covers_capsule(a, b, 0.012, region_lo, region_hi)  # wider than the fan


def test_a_step_whose_stick_turned_more_than_its_margin_proves_nothing() -> None:
    margins = FreeMargins.from_thresholds(0.006, 2.0, 4.0, 2000.0)
    sweeps = FreeSweeps(margins)
    tips = np.array([[0.75, 0.0, 0.05], [0.75, 0.002, 0.05]])
    axes = np.array([_axis(30.0, 30.0), _axis(31.0, 30.0)])  # 1 degree: 5 mm at the root
    assert sweeps.add_move(tips - STICK_M * axes, tips) == 0
    assert not sweeps.covers_points(tips).any()


# -- the descent across a part-filled cell (covered_leg, fan_offsets_m) ----------------------


class _StickOnly:
    """Kinematics of a stick alone held at one direction: the joints are the tip's position
    (a test double for :func:`hapex.core.free_sweeps.covered_leg`)."""

    def __init__(self, axis: np.ndarray) -> None:
        self.axis = axis

    def fk_tip(self, q: np.ndarray) -> np.ndarray:
        t = np.eye(4)
        t[:3, 3] = np.asarray(q, float)[:3]
        return t

    def ik_tip(self, p: np.ndarray, _seed: np.ndarray):  # type: ignore[no-untyped-def]
        from types import SimpleNamespace

        return SimpleNamespace(converged=True, q=np.asarray(p, float))

    def joint_delta(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.asarray(b, float) - np.asarray(a, float)

    def collision_capsules(self, q: np.ndarray):  # type: ignore[no-untyped-def]
        from hapex.core.arm_parts import Capsule, Part

        tip = np.asarray(q, float)[:3]
        return [Capsule("tool_stick", Part.STICK, tip - STICK_M * self.axis, tip, 0.006)]


def _leg_world():  # type: ignore[no-untyped-def]
    """A 2x2x2 grid of 6 cm cells (x 0.60..0.72, z 0..0.12); a descent down (0.69, 0.03) from
    0.09 to 0.03 m at 30 down, heading +x: its stick, trailing back over the column's rear
    face, enters the cell behind the column's bottom cell, C = (1, 0, 0), below a tip height
    of about 0.05 m; every other cell is allowed (known free, or the leg's open cell)."""
    from hapex.core.collision import CollisionScene
    from hapex.core.grid import GridSpec

    g = GridSpec((2, 2, 2), 0.06, (0.60, -0.06, 0.0))
    scene = CollisionScene(g, (-0.2, -0.1, -0.5), (0.0, 0.1, -0.4))  # every cell an obstacle
    axis = _axis(30.0, 0.0)
    c = (1, 0, 0)
    return g, scene, _StickOnly(axis), axis, c, (lambda cell: cell != c)


def _fan(axis: np.ndarray, top: np.ndarray, bottom: np.ndarray, offsets) -> FreeSweeps:  # type: ignore[no-untyped-def]
    fs = FreeSweeps(FreeMargins.from_thresholds(0.006, 2.0, 4.0, 2000.0))
    n = np.cross(axis, [0.0, 0.0, 1.0])
    n /= np.linalg.norm(n)
    for a in offsets:
        fs.add_move(*_move(top + a * n, bottom + a * n, axis, steps=60))
    return fs


def test_a_fans_offsets_cover_the_band_they_are_asked_for_nearest_first() -> None:
    from hapex.core.free_sweeps import VOXEL_M, fan_offsets_m

    rho = 0.0014
    half = rho - 0.5 * np.sqrt(3.0) * VOXEL_M
    offs = fan_offsets_m(-0.0085, 0.0085, rho)
    assert [abs(o) for o in offs] == sorted(abs(o) for o in offs)
    band = np.linspace(-0.0085, 0.0085, 1001)
    assert all(min(abs(x - o) for o in offs) <= half + 1e-12 for x in band)
    assert fan_offsets_m(-0.0085, 0.0085, 0.0004) == []  # a voxel does not fit in the slab


def test_a_descent_crosses_a_part_filled_cell_only_as_far_as_the_fan_proves_it_free() -> None:
    """Without sweeps the leg stops where its stick would enter C (it wants C); a fan of
    sweeps beside the leg, at the offsets fan_offsets_m gives, lets it go down across C, to
    within the stick's reach (over cos(pitch)) of the fan's bottom; with the fan's middle
    sweeps missing, not past where the map stops it."""
    from hapex.core.free_sweeps import DESCENT_MARGIN_M, covered_leg, fan_offsets_m

    g, scene, model, axis, c, may = _leg_world()
    top, bottom = np.array([0.69, 0.03, 0.09]), np.array([0.69, 0.03, 0.03])
    empty = FreeSweeps(FreeMargins.from_thresholds(0.006, 2.0, 4.0, 2000.0))
    alone = covered_leg(model, scene, g, top, bottom, may, empty)
    assert alone.point_m is not None and 0.045 < alone.point_m[2] < 0.06
    assert alone.wanted == {c} and alone.crossed == frozenset()
    assert alone.bottom_m is not None and alone.bottom_m[2] == pytest.approx(0.03)

    need = 0.006 + DESCENT_MARGIN_M + 0.002
    offsets = fan_offsets_m(-need, need, empty.margins.free_radius_m)
    fanned = covered_leg(model, scene, g, top, bottom, may, _fan(axis, top, bottom, offsets))
    assert fanned.point_m is not None
    assert fanned.point_m[2] < alone.point_m[2] - 0.005  # deeper across C
    # ... but never near the fan's own bottom: the stick's rim below its axis in C is proved
    # free only by sweeps whose tips went lower than the descent's by the rim's reach over
    # cos(pitch), (6 + 2 + 1) mm / cos 30 = 10.4 mm (why a fan stopped by a box top cannot
    # bring the descent's tip down onto that top; BENCHMARKS.md 6b, eleventh session)
    assert fanned.point_m[2] > 0.03 + 0.009
    assert fanned.crossed == {c}

    gap = [o for o in offsets if abs(o) > 0.002]  # the middle sweeps missing
    holed = covered_leg(model, scene, g, top, bottom, may, _fan(axis, top, bottom, gap))
    assert holed.point_m is not None and holed.point_m[2] >= alone.point_m[2] - 1e-9
