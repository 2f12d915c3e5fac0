"""Coverage planners: the thesis heuristic by hand on small layers, the others, paths."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hapex.config import GridConfig
from hapex.core.coverage_sim import occupied_cells, reachable_free, simulate
from hapex.core.grid import CellState, GridSpec
from hapex.core.map import ExplorationMap
from hapex.core.planners import PLANNERS, make_planner, merge_segments
from hapex.core.planners.base import Step, free_bfs, straightest_path
from hapex.core.planners.compact import CompactPlanner
from hapex.core.planners.neural import ShuntingNetwork, ShuntingParams
from hapex.core.world import Box, World, load_world
from hapex.errors import UserError

EMPTY = World("empty", ())
THESIS = GridConfig(cell_size_m=0.1, first_layer_x_m=0.5, bottom_z_m=0.1)


def layer(w: int, h: int, d: int = 1) -> GridSpec:
    return GridSpec((w, h, d), 0.1, (0.5, -w * 0.05, 0.1))


def boxed(grid: GridSpec, cells: list[tuple[int, int, int]]) -> World:
    """A world with one box filling exactly each listed cell."""
    return World("test", tuple(Box(*grid.cell_bounds_m(c)) for c in cells))


def visits(result):
    return [(v.target[:2], v.state is CellState.OCCUPIED) for v in result.visits]


# -- paths -----------------------------------------------------------------------------------


def test_merge_segments_joins_collinear_steps():
    path = ((0, 0, 0), (1, 0, 0), (2, 0, 0), (2, 1, 0), (2, 2, 0), (2, 2, 1))
    assert merge_segments(path) == (
        ((0, 0, 0), (2, 0, 0)),
        ((2, 0, 0), (2, 2, 0)),
        ((2, 2, 0), (2, 2, 1)),
    )
    assert merge_segments(((1, 1, 1),)) == ()
    assert Step((0, 0, 1), ((0, 0, 0),)).segments == ()


def test_straightest_path_goes_through_free_cells_only_with_few_turns():
    g = layer(4, 4)
    m = ExplorationMap(g)
    for w in range(4):
        for h in range(4):
            m.classify((w, h, 0), CellState.FREE)
    path = straightest_path(m, (0, 0, 0), (3, 3, 0))
    assert len(path) == 7
    assert len(merge_segments(path)) == 2  # one turn, not a staircase
    m2 = ExplorationMap(g)
    for c in ((0, 0, 0), (1, 0, 0), (2, 0, 0), (2, 1, 0)):
        m2.classify(c, CellState.FREE)
    m2.classify((1, 1, 0), CellState.OCCUPIED)
    path2 = straightest_path(m2, (0, 0, 0), (2, 1, 0))
    assert path2 == ((0, 0, 0), (1, 0, 0), (2, 0, 0), (2, 1, 0))
    with pytest.raises(ValueError):
        straightest_path(m2, (0, 0, 0), (0, 1, 0))


def test_unknown_planner_name_is_a_user_error():
    with pytest.raises(UserError, match="available: compact"):
        make_planner("astar", layer(2, 2))
    assert set(PLANNERS) == {"compact", "random", "neural", "sweep"}


# -- compact: equation 4.2 and its tie-breaks, by hand ---------------------------------------


def test_compact_goes_to_the_neighbour_with_most_classified_neighbours():
    # 3x3 layer, free (0,0) (1,0) (0,1), tool in (1,0):
    # f(2,0) = |{(1,0)}| = 1; f(1,1) = |{(1,0), (0,1)}| = 2  -> (1,1)
    g = layer(3, 3)
    m = ExplorationMap(g)
    for c in ((0, 0, 0), (1, 0, 0), (0, 1, 0)):
        m.classify(c, CellState.FREE)
    p = CompactPlanner(g, seed=0)
    assert p.f(m, (2, 0, 0)) == 1 and p.f(m, (1, 1, 0)) == 2 and p.f(m, (0, 0, 0)) == 0
    step = p.next_step(m, (1, 0, 0), frozenset(g.indices()))
    assert step == Step((1, 1, 0), ((1, 0, 0),))


def test_compact_breaks_a_tie_on_the_neighbours_sum_of_f():
    # 4x4 layer. Free (0,0) (1,0) (1,1); occupied (0,1) (3,2); tool in (1,1).
    # Candidates (2,1) and (1,2) both have f = 1 (only (1,1) is classified around them).
    # Sum over (2,1)'s neighbours: f(2,0)=1 [(1,0)] + f(3,1)=1 [(3,2)] + f(2,2)=1 [(3,2)] = 3
    # Sum over (1,2)'s neighbours: f(0,2)=1 [(0,1)] + f(2,2)=1 + f(1,3)=0 = 2  -> (2,1)
    g = layer(4, 4)
    m = ExplorationMap(g)
    for c in ((0, 0, 0), (1, 0, 0), (1, 1, 0)):
        m.classify(c, CellState.FREE)
    for c in ((0, 1, 0), (3, 2, 0)):
        m.classify(c, CellState.OCCUPIED)
    p = CompactPlanner(g, seed=0)
    assert p.f(m, (2, 1, 0)) == p.f(m, (1, 2, 0)) == 1
    assert p.neighbour_sum(m, (2, 1, 0)) == 3 and p.neighbour_sum(m, (1, 2, 0)) == 2
    for seed in range(5):  # no randomness left in this decision
        step = CompactPlanner(g, seed).next_step(m, (1, 1, 0), frozenset(g.indices()))
        assert step is not None and step.target == (2, 1, 0)


def test_compact_goes_to_the_nearest_unvisited_cell_through_free_cells():
    # 3x3 layer: free (0,0) (1,0) (2,0), occupied (0,1) (1,1); tool in (0,0), no neighbour
    # left: the nearest unknown cell is (2,1), two free cells away.
    g = layer(3, 3)
    m = ExplorationMap(g)
    for c in ((0, 0, 0), (1, 0, 0), (2, 0, 0)):
        m.classify(c, CellState.FREE)
    for c in ((0, 1, 0), (1, 1, 0)):
        m.classify(c, CellState.OCCUPIED)
    step = CompactPlanner(g, 0).next_step(m, (0, 0, 0), frozenset(g.indices()))
    assert step is not None
    assert step.target == (2, 1, 0)
    assert step.path == ((0, 0, 0), (1, 0, 0), (2, 0, 0))
    assert step.segments == (((0, 0, 0), (2, 0, 0)),)


def mirror(seq):
    return [((h, w), o) for (w, h), o in seq]


def test_compact_on_a_free_3x3_layer_by_hand():
    # From (0,0) the first move is a true tie ((1,0) and (0,1): f = 1, sums 0): random.
    # After (1,0): f(2,0)=1, f(1,1)=1; sums 0 and 1 [f(0,1)=1] -> (1,1); then (0,1) f=2;
    # (0,2); (1,2) f=2; (2,2); (2,1); (2,0): a Hamiltonian path, 0.8 m.
    expected = [((1, 0), False), ((1, 1), False), ((0, 1), False), ((0, 2), False),
                ((1, 2), False), ((2, 2), False), ((2, 1), False), ((2, 0), False)]  # fmt: skip
    g = layer(3, 3)
    seen_first = set()
    for seed in range(8):
        r = simulate(CompactPlanner(g, seed), EMPTY, g)
        seq = visits(r)
        assert seq in (expected, mirror(expected))
        seen_first.add(seq[0][0])
        assert r.grid_path_m == pytest.approx(0.8) and r.transits == 0
    assert seen_first == {(1, 0), (0, 1)}  # the seed decides the tie


def test_compact_on_a_3x3_layer_with_an_obstacle_in_the_middle_by_hand():
    # After (1,0): f(2,0)=1, f(1,1)=1, sums 0 and 1 -> probe (1,1): a bump, stay in (1,0).
    # Then (2,0); (2,1) f=2 [(2,0), (1,1)]; (2,2); (1,2) f=2; (0,2); (0,1) f=3.
    expected = [((1, 0), False), ((1, 1), True), ((2, 0), False), ((2, 1), False),
                ((2, 2), False), ((1, 2), False), ((0, 2), False), ((0, 1), False)]  # fmt: skip
    g = layer(3, 3)
    world = boxed(g, [(1, 1, 0)])
    for seed in range(4):
        r = simulate(CompactPlanner(g, seed), world, g)
        assert visits(r) in (expected, mirror(expected))
        assert (r.moves, r.bumps, r.transits) == (7, 1, 0)
        assert r.grid_path_m == pytest.approx(r.lower_bound_m) == pytest.approx(0.8)


def test_compact_covers_layers_nearest_first_and_starts_each_where_the_last_ended():
    g = layer(2, 2, d=3)
    r = simulate(CompactPlanner(g, 0), EMPTY, g)
    depths = [v.target[2] for v in r.visits]
    assert depths == sorted(depths)
    for a, b in zip(r.visits, r.visits[1:], strict=False):
        if b.target[2] != a.target[2]:
            assert b.target[:2] == a.target[:2] and not b.path[1:]  # straight ahead, no transit
    assert r.grid_path_m == pytest.approx(1.1)


def test_compact_is_optimal_on_the_free_thesis_layer_for_seed_0():
    # The heuristic's last tie-break is random: with seed 0 the free 10x10 layer is covered
    # without revisiting a cell (9.9 m, as in the thesis); other seeds may revisit a few.
    g = THESIS.spec((10, 10, 1))
    assert simulate(CompactPlanner(g, 0), EMPTY, g).grid_path_m == pytest.approx(9.9)
    worst = max(simulate(CompactPlanner(g, s), EMPTY, g).grid_path_m for s in range(1, 4))
    assert worst <= 9.9 * 1.1


# -- random, neural -------------------------------------------------------------------------


def test_random_is_reproducible_with_the_seed_and_varies_without_it():
    g = layer(5, 5)
    a = simulate(make_planner("random", g, 3), EMPTY, g)
    b = simulate(make_planner("random", g, 3), EMPTY, g)
    assert a.visits == b.visits
    paths = {tuple(simulate(make_planner("random", g, s), EMPTY, g).visits) for s in range(6)}
    assert len(paths) > 1


def test_shunting_activity_stays_within_minus_d_and_b():
    p = ShuntingParams()
    net = ShuntingNetwork(6, 5, p)
    rng = np.random.default_rng(1)
    inputs = rng.choice([p.e, 0.0, -p.e], size=(6, 5))
    net.step(inputs, 400)
    assert net.x.max() <= p.b and net.x.min() >= -p.d
    # unknown cells are attracting, obstacles repelling, known-free cells in between
    assert net.x[inputs == p.e].min() > net.x[inputs == 0.0].max() >= 0.0
    assert net.x[inputs == -p.e].max() < 0.0


def test_neural_follows_activity_and_covers_a_layer_with_obstacles():
    g = layer(6, 6)
    world = boxed(g, [(2, 2, 0), (2, 3, 0), (3, 2, 0)])
    r = simulate(make_planner("neural", g), world, g)
    assert r.cells["unknown"] == 0 and r.cells["occupied"] == 3
    assert r.visits[0].target in ((1, 0, 0), (0, 1, 0))


# -- every planner, every world: legal steps, complete coverage -------------------------------


@st.composite
def worlds(draw):
    w, h, d = draw(st.integers(2, 5)), draw(st.integers(2, 5)), draw(st.integers(1, 3))
    g = layer(w, h, d)
    cells = draw(
        st.lists(
            st.tuples(st.integers(0, w - 1), st.integers(0, h - 1), st.integers(0, d - 1)),
            max_size=w * h * d // 3,
        )
    )
    return g, boxed(g, [c for c in cells if c != (0, 0, 0)])


@settings(max_examples=25, deadline=None)
@given(worlds(), st.sampled_from(sorted(PLANNERS)), st.integers(0, 3))
def test_every_planner_covers_every_approachable_cell_with_legal_steps(gw, name, seed):
    grid, world = gw
    # simulate() checks every step: transits only through known-free cells, face-neighbour
    # moves, targets unknown and in reach (it raises otherwise)
    r = simulate(make_planner(name, grid, seed), world, grid)
    truth = occupied_cells(grid, world)
    free = reachable_free(grid, truth, frozenset(grid.indices()), (0, 0, 0))
    m = r.final_map
    assert set(m.cells(CellState.FREE)) == free
    bordering = {n for c in free for n in grid.neighbours6(c) if n in truth}
    assert set(m.cells(CellState.OCCUPIED)) == bordering
    # blocked exactly where no free path leads: every other cell was reached
    assert set(m.cells(CellState.BLOCKED)) == set(grid.indices()) - free - bordering
    assert r.grid_path_m >= r.lower_bound_m - 1e-9


def test_planners_respect_the_in_reach_mask():
    g = layer(4, 4)
    reach = frozenset(i for i in g.indices() if i[0] + i[1] < 5)
    for name in PLANNERS:
        r = simulate(make_planner(name, g, 0), EMPTY, g, in_reach=reach)
        assert all(v.target in reach for v in r.visits)
        assert r.cells["out_of_reach"] == 16 - len(reach)
        assert r.cells["unknown"] == 0


# -- sweep: the targets -----------------------------------------------------------------------


@pytest.mark.parametrize("shape, optimum_m", [((10, 10, 1), 9.9), ((10, 10, 5), 49.9),
                                              ((10, 10, 6), 59.9), ((7, 5, 3), 10.4)])  # fmt: skip
def test_sweep_is_optimal_on_free_grids(shape, optimum_m):
    g = THESIS.spec(shape)
    r = simulate(make_planner("sweep", g), EMPTY, g)
    assert r.grid_path_m == pytest.approx(optimum_m)
    assert r.transits == 0


def test_sweep_is_within_ten_percent_of_the_bound_and_beats_compact_in_3d():
    g = THESIS.spec((10, 10, 5))
    world = load_world("thesis-benchmark")
    sweep = simulate(make_planner("sweep", g), world, g)
    assert sweep.grid_path_m <= 1.10 * sweep.lower_bound_m
    compact = [simulate(CompactPlanner(g, s), world, g).grid_path_m for s in range(2)]
    assert sweep.grid_path_m < min(compact)


def test_sweep_is_within_ten_percent_of_the_bound_and_beats_compact_in_2d():
    s = THESIS.cell_size_m
    g = GridSpec.placed((10, 10, 1), s, THESIS.first_layer_x_m + s, THESIS.bottom_z_m)
    world = load_world("thesis-benchmark")
    sweep = simulate(make_planner("sweep", g), world, g)
    assert sweep.grid_path_m <= 1.10 * sweep.lower_bound_m
    compact = [simulate(CompactPlanner(g, seed), world, g).grid_path_m for seed in range(5)]
    assert sweep.grid_path_m < min(compact)


def test_sweep_counts_the_grid_edge_as_a_closed_side():
    g = layer(3, 3)
    m = ExplorationMap(g)
    p = make_planner("sweep", g)
    assert p.closed_sides(m, (0, 0, 0)) == 2  # corner: two edges
    assert p.closed_sides(m, (1, 0, 0)) == 1
    assert p.closed_sides(m, (1, 1, 0)) == 0
    m.classify((0, 1, 0), CellState.OCCUPIED)
    assert p.closed_sides(m, (1, 1, 0)) == 1


def test_sweep_bumps_what_continues_a_known_obstacle_before_moving_on():
    # 4x3x2 grid: layer 0 known, free but for (2,1,0); the tool in (1,1,1). Behind the
    # occupied (2,1,0), (2,1,1) is probably solid too (obstacles extend in depth): it is
    # probed first, while the tool is next to it.
    g = GridSpec((4, 3, 2), 0.1, (0.5, -0.2, 0.1))
    m = ExplorationMap(g)
    for c in m.layer(0):
        if c != (2, 1, 0):
            m.classify(c, CellState.FREE)
    m.classify((2, 1, 0), CellState.OCCUPIED)
    m.classify((1, 1, 1), CellState.FREE)
    p = make_planner("sweep", g)
    assert p.likely_occupied(m, (1, 1, 1), (2, 1, 1))
    assert not p.likely_occupied(m, (1, 1, 1), (1, 2, 1))
    step = p.next_step(m, (1, 1, 1), frozenset(g.indices()))
    assert step == Step((2, 1, 1), ((1, 1, 1),))


def test_neural_never_probes_an_obstacle_and_transits_when_all_neighbours_are_known():
    g = layer(3, 3)
    m = ExplorationMap(g)
    reach = frozenset(g.indices())
    m.classify((1, 1, 0), CellState.FREE)
    m.classify((2, 1, 0), CellState.OCCUPIED)
    p = make_planner("neural", g)
    step = p.next_step(m, (1, 1, 0), reach)
    assert step is not None and not step.is_transit
    assert step.target in {(0, 1, 0), (1, 0, 0), (1, 2, 0)}
    # every neighbour of (1,1) known: go to the nearest unknown cell through free cells
    for c in ((0, 1, 0), (1, 0, 0), (1, 2, 0)):
        m.classify(c, CellState.FREE)
    step = p.next_step(m, (1, 1, 0), reach)
    assert step is not None and step.is_transit and len(step.path) == 2
    assert cells_unknown_next_to(m, step.launch, step.target)


def cells_unknown_next_to(m, launch, target):
    return m.is_free(launch) and m.is_unknown(target)


def test_sweep_beats_compact_on_seeded_random_box_worlds():
    from hapex.core.coverage_sim import random_world

    g = THESIS.spec((8, 8, 3))
    over = {"sweep": [], "compact": []}
    for seed in range(12):
        world = random_world(g, seed)
        for name, ratios in over.items():
            r = simulate(make_planner(name, g, seed), world, g)
            ratios.append(r.grid_path_m / r.lower_bound_m - 1.0)
    mean = {name: sum(v) / len(v) for name, v in over.items()}
    assert mean["sweep"] < 0.10
    assert mean["sweep"] < mean["compact"]


def test_the_breadth_first_search_by_the_neighbour_table_is_the_plain_one():
    """free_bfs with a start of plain ints walks the grid's neighbour table (issue 9, seventh
    session); with the same start as numpy ints it takes neighbours6 itself. Both give the same
    distances and parents in the same order, on random maps of free cells."""
    grid = GridSpec((5, 4, 3), 0.06, (0.5, -0.15, 0.0))
    table = grid.neighbour_table()
    assert list(table) == list(grid.indices())
    assert all(table[c] == tuple(grid.neighbours6(c)) for c in grid.indices())
    rng = np.random.default_rng(5)
    cells = list(grid.indices())
    for _ in range(60):
        m = ExplorationMap(grid)
        for c in cells:
            if rng.random() < 0.7:
                m.classify(c, CellState.FREE)
        start = cells[int(rng.integers(len(cells)))]
        by_table = free_bfs(m, start)
        plain = free_bfs(m, tuple(np.int64(v) for v in start))
        assert list(by_table[0].items()) == list(plain[0].items())
        assert list(by_table[1].items()) == list(plain[1].items())
