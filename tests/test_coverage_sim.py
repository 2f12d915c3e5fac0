"""The grid-only simulator: ground truth, cost model, lower bound, determinism."""

import pytest

from hapex.config import GridConfig
from hapex.core.coverage_sim import lower_bound_cells, occupied_cells, simulate
from hapex.core.grid import CellState, GridSpec
from hapex.core.planners import make_planner
from hapex.core.planners.base import Planner, Step
from hapex.core.world import Box, World, load_world
from hapex.errors import UserError

EMPTY = World("empty", ())


def layer(w: int, h: int, d: int = 1) -> GridSpec:
    return GridSpec((w, h, d), 0.1, (0.5, -w * 0.05, 0.1))


class Script(Planner):
    """A planner that plays back fixed steps (to check the accounting)."""

    name = "script"

    def __init__(self, grid, steps):
        super().__init__(grid, 0)
        self.steps = list(steps)

    def next_step(self, cells, current, in_reach):
        return self.steps.pop(0) if self.steps else None


def test_cost_model_move_bump_and_transit():
    # 3x2 layer, (1,0) occupied. Tool in (0,0).
    g = layer(3, 2)
    world = World("t", (Box(*g.cell_bounds_m((1, 0, 0))),))
    steps = [
        Step((1, 0, 0), ((0, 0, 0),)),  # bump: 1 cell, stay in (0,0)
        Step((0, 1, 0), ((0, 0, 0),)),  # move: 1 cell, now in (0,1)
        Step((1, 1, 0), ((0, 1, 0),)),  # move
        Step((2, 1, 0), ((1, 1, 0),)),  # move
        Step((2, 0, 0), ((2, 1, 0),)),  # move, now in (2,0)
    ]
    r = simulate(Script(g, steps), world, g)
    assert (r.moves, r.bumps, r.transits, r.transit_cells) == (4, 1, 0, 0)
    assert r.grid_path_m == pytest.approx(0.5)
    assert r.cells == {"unknown": 0, "free": 5, "occupied": 1, "out_of_reach": 0, "blocked": 0}
    assert r.lower_bound_m == pytest.approx(0.5)
    assert [v.state for v in r.visits][:2] == [CellState.OCCUPIED, CellState.FREE]


def test_a_transit_costs_its_path_through_free_cells_then_the_probe():
    g = layer(4, 1)
    steps = [
        Step((1, 0, 0), ((0, 0, 0),)),
        Step((2, 0, 0), ((1, 0, 0),)),
        # back to (0,0) through (1,0): 2 cells, then... (0,0) has no unknown neighbour in
        # this row, so probe (3,0) from (2,0) after a transit (2,0)->(1,0)->(2,0) is silly
        # but legal: 2 transit cells + 1 probe
        Step((3, 0, 0), ((2, 0, 0), (1, 0, 0), (2, 0, 0))),
    ]
    r = simulate(Script(g, steps), EMPTY, g)
    assert (r.moves, r.bumps, r.transits, r.transit_cells) == (3, 0, 1, 2)
    assert r.grid_path_m == pytest.approx(0.5)
    assert r.transit_path_m == pytest.approx(0.2)


@pytest.mark.parametrize(
    "bad",
    [
        Step((2, 0, 0), ((0, 0, 0),)),  # not a neighbour of the launch cell
        Step((1, 0, 0), ((1, 0, 0),)),  # does not start where the tool is
        Step((2, 0, 0), ((0, 0, 0), (1, 0, 0))),  # transit through an unknown cell
        Step((0, 0, 0), ((0, 0, 0),)),  # already known
    ],
)
def test_illegal_steps_are_refused(bad):
    g = layer(3, 1)
    with pytest.raises(ValueError):
        simulate(Script(g, [bad]), EMPTY, g)


def test_a_run_over_its_step_budget_is_stopped():
    g = layer(3, 1)
    with pytest.raises(RuntimeError, match="did not finish"):
        simulate(make_planner("sweep", g), EMPTY, g, max_steps=1)


def test_cells_behind_obstacles_end_blocked_and_the_bound_counts_only_what_borders_free():
    # 4x1 row: start | occupied | free (unreachable) | free (unreachable)
    g = layer(4, 1)
    world = World("t", (Box(*g.cell_bounds_m((1, 0, 0))),))
    r = simulate(make_planner("compact", g), world, g)
    assert r.cells["blocked"] == 2 and r.cells["occupied"] == 1 and r.cells["free"] == 1
    assert r.final_map.reason((2, 0, 0)).value == "enclosed"
    assert (r.moves, r.bumps) == (0, 1)
    assert r.lower_bound_m == pytest.approx(0.1) == pytest.approx(r.grid_path_m)


def test_thesis_2d_benchmark_ground_truth_and_lower_bound():
    # The second-nearest layer of the thesis benchmark: floor object w 3..5 x h 0..2 (9
    # cells), overhang w 1..7 x h 5..6 (14 cells). In the layer alone, (4,0) and (4,1) are
    # walled in by the object itself and the floor: blocked. 77 free cells, 21 occupied
    # cells border them: (77 - 1 + 21) * 0.1 m = 9.7 m.
    s = 0.1
    g = GridSpec.placed((10, 10, 1), s, 0.5 + s, 0.1)
    world = load_world("thesis-benchmark")
    truth = occupied_cells(g, world)
    assert len(truth) == 23
    assert {(4, 0, 0), (4, 1, 0), (1, 5, 0), (7, 6, 0)} <= truth
    assert lower_bound_cells(g, truth, frozenset(g.indices()), (0, 0, 0)) == 97
    r = simulate(make_planner("sweep", g), world, g)
    assert r.cells["blocked"] == 2 and r.cells["free"] == 77 and r.cells["occupied"] == 21
    assert r.lower_bound_m == pytest.approx(9.7)


def test_free_grid_bound_is_cells_minus_one():
    g = GridConfig().spec((10, 10, 6))
    assert lower_bound_cells(g, frozenset(), frozenset(g.indices()), (0, 0, 0)) == 599


def test_same_seed_same_run():
    g = layer(6, 5, 2)
    world = World("t", (Box((0.6, -0.2, 0.2), (0.7, 0.1, 0.4)),))
    for name in ("compact", "random", "neural", "sweep"):
        a = simulate(make_planner(name, g, 7), world, g)
        b = simulate(make_planner(name, g, 7), world, g)
        assert a.visits == b.visits and a.summary() == b.summary()


def test_start_cell_must_be_free_and_inside():
    g = layer(2, 2)
    world = World("t", (Box(*g.cell_bounds_m((0, 0, 0))),))
    with pytest.raises(UserError, match="occupied"):
        simulate(make_planner("sweep", g), world, g)
    with pytest.raises(UserError, match="outside"):
        simulate(make_planner("sweep", g), EMPTY, g, start=(5, 0, 0))
    r = simulate(make_planner("sweep", g), world, g, start=(1, 1, 0))
    assert r.start == (1, 1, 0) and r.cells["occupied"] == 1


def test_summary_has_the_bench_fields():
    g = layer(3, 3)
    s = simulate(make_planner("compact", g, 2), EMPTY, g).summary()
    for key in ("planner", "world", "grid", "cell_size_m", "origin_m", "seed", "grid_path_m",
                "moves", "bumps", "transits", "lower_bound_m", "cells"):  # fmt: skip
        assert key in s
    assert s["grid"] == "3x3x1" and s["seed"] == 2 and s["cells"]["free"] == 9


def test_random_worlds_are_seeded_on_cell_boundaries_and_keep_the_start_free():
    from hapex.core.coverage_sim import random_world

    g = GridConfig(cell_size_m=0.1, first_layer_x_m=0.5, bottom_z_m=0.1).spec((6, 5, 3))
    a, b = random_world(g, 3), random_world(g, 3)
    assert a == b and a.name == "random-3"
    assert random_world(g, 4) != a
    for seed in range(20):
        w = random_world(g, seed)
        assert 1 <= len(w.boxes) <= 4 or not w.boxes
        assert (0, 0, 0) not in occupied_cells(g, w)
        for box in w.boxes:  # whole cells only
            for v, o in zip(box.min_m + box.max_m, g.origin_m + g.origin_m, strict=True):
                assert ((v - o) / 0.1) == pytest.approx(round((v - o) / 0.1), abs=1e-9)
