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
