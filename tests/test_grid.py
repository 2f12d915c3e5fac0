import pytest

from hapex.core.grid import GridSpec, parse_grid
from hapex.errors import GridSpecError


def test_parse_grid_accepts_w_h_d():
    assert parse_grid("10x10x6") == (10, 10, 6)
    assert parse_grid(" 3X4x5 ") == (3, 4, 5)


BAD = ["", "10x10", "10x10x0", "axbxc", "10x10x6x1", "-1x2x3", "1000x1x1"]


@pytest.mark.parametrize("bad", BAD)
def test_parse_grid_rejects_malformed(bad):
    with pytest.raises(GridSpecError):
        parse_grid(bad)


def test_thesis_placement_centres_and_indices():
    g = GridSpec.placed((10, 10, 6), 0.1, first_layer_x_m=0.5, bottom_z_m=0.1)
    assert g.origin_m == pytest.approx((0.5, -0.5, 0.1))
    assert g.center_m((0, 0, 0)) == pytest.approx((0.55, -0.45, 0.15))
    assert g.center_m((9, 9, 5)) == pytest.approx((1.05, 0.45, 1.05))
    assert g.index_of(g.center_m((3, 7, 2))) == (3, 7, 2)
    assert g.index_of((0.4, 0.0, 0.5)) is None
    assert len(list(g.neighbours6((0, 0, 0)))) == 3
    assert len(list(g.neighbours6((4, 4, 2)))) == 6


@pytest.mark.parametrize(
    "world_name, grid",
    [
        (
            "thesis-benchmark",
            GridSpec.placed((10, 10, 6), 0.1, first_layer_x_m=0.5, bottom_z_m=0.1),
        ),
        ("benchmark", GridSpec.placed((10, 10, 6), 0.06, first_layer_x_m=0.6, bottom_z_m=-0.1)),
    ],
)
def test_benchmark_worlds_occupy_the_thesis_cells(world_name, grid):
    from hapex.core.world import load_world

    world = load_world(world_name)
    g = grid
    occupied = {i for i in g.indices() if world.occupies(*g.cell_bounds_m(i))}
    assert (4, 0, 1) in occupied and (4, 2, 3) in occupied
    assert (4, 3, 1) not in occupied and (4, 4, 1) not in occupied  # the gap
    assert (4, 5, 1) in occupied and (7, 6, 4) in occupied
    assert not any(i[2] == 0 for i in occupied)  # nearest layer is free
    assert len(occupied) == 3 * 3 * 3 + 7 * 2 * 4
