"""How far a world box reaches into a cell (the audit's measure of a cell held free that the
truth calls occupied)."""

from __future__ import annotations

import pytest

from hapex.core.grid import GridSpec
from hapex.core.world import Box, World
from hapex.sim.audit import reach_into_cell_m, sliver_depths_m

LO, HI = (0.60, -0.03, -0.10), (0.66, 0.03, -0.04)


def _world(*boxes: tuple[tuple[float, float, float], tuple[float, float, float]]) -> World:
    return World("w", tuple(Box(lo, hi, f"b{k}") for k, (lo, hi) in enumerate(boxes)))


def test_a_box_over_the_centre_reaches_half_the_cell() -> None:
    w = _world(((0.62, -0.01, -0.50), (0.64, 0.01, 0.50)))
    assert reach_into_cell_m(LO, HI, w) == pytest.approx(0.03)


def test_a_sliver_reaches_its_thickness_and_a_touching_box_nothing() -> None:
    sliver = _world(((0.65, -1.0, -1.0), (0.70, 1.0, 1.0)))  # 1 cm inside the far face
    assert reach_into_cell_m(LO, HI, sliver) == pytest.approx(0.01)
    corner = _world(((0.64, 0.02, -1.0), (0.70, 1.0, 1.0)))  # a 2 x 1 cm corner column
    assert reach_into_cell_m(LO, HI, corner) == pytest.approx(0.01)
    touching = _world(((0.66, -1.0, -1.0), (0.70, 1.0, 1.0)))
    assert reach_into_cell_m(LO, HI, touching) == 0.0
    both = _world(((0.65, -1.0, -1.0), (0.70, 1.0, 1.0)), ((0.60, -1.0, -1.0), (0.618, 1.0, 1.0)))
    assert reach_into_cell_m(LO, HI, both) == pytest.approx(0.018)


def test_sliver_depths_follow_the_grids_cells() -> None:
    g = GridSpec((1, 1, 2), 0.06, (0.60, -0.03, -0.10))
    w = _world(((0.715, -1.0, -1.0), (0.80, 1.0, 1.0)))  # 5 mm into the second layer
    assert sliver_depths_m(g, w, [(0, 0, 0), (0, 0, 1)]) == [0.0, 0.005]
