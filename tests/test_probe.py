"""``hapex probe`` on the simulated rig (SimClock, small grid): elevations over boxes of known
heights, free floor, the descent's safety rule, a second request from the first one's map, the
terrain of a hand-built map, and the command's user errors."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from hapex.cli.app import main
from hapex.config import WORLDS_DIR
from hapex.core.descent import ProbeReason, descent_candidates
from hapex.core.grid import CellState, GridSpec
from hapex.core.map import ExplorationMap
from hapex.core.request_order import order_requests
from hapex.core.terrain import column_terrain, terrain, terrain_to_dict
from hapex.core.world import load_world
from tests.simrig import grid, make_rig, model, profile

SHAPE = (6, 6, 4)
STEPS = str(WORLDS_DIR / "steps.toml")
LOW_TOP_M, HIGH_TOP_M = 0.03, 0.08


# -- pure parts --------------------------------------------------------------------------------


def _hand_built() -> ExplorationMap:
    g = GridSpec((3, 5, 1), 0.1, (0.5, -0.15, 0.0))
    m = ExplorationMap(g)
    # column w=0: ground at 0.2 m (two occupied cells), free above up to the top
    for h, st in enumerate([CellState.OCCUPIED] * 2 + [CellState.FREE] * 3):
        m.classify((0, h, 0), st)
    # column w=1: free from the bottom, an overhang at h=3 (clearance 0.3 m), unknown above
    for h, st in enumerate([CellState.FREE] * 3 + [CellState.OCCUPIED]):
        m.classify((1, h, 0), st)
    # column w=2: unknown under the lowest free cell
    m.classify((2, 3, 0), CellState.FREE)
    return m


def test_terrain_of_a_hand_built_map() -> None:
    cells = _hand_built()
    cols = {c.index: c for c in terrain(cells)}
    g0 = cols[(0, 0)]
    assert (g0.ground, g0.ground_m, g0.overhang, g0.clearance_m) == (
        "surface", pytest.approx(0.2), "none", pytest.approx(0.3)
    )  # fmt: skip
    g1 = cols[(1, 0)]
    assert (g1.ground, g1.ground_m, g1.ground_below_m) == ("below_grid", None, 0.0)
    assert (g1.overhang, g1.overhang_m, g1.clearance_m) == (
        "surface", pytest.approx(0.3), pytest.approx(0.3)
    )  # fmt: skip
    g2 = cols[(2, 0)]
    assert (g2.ground, g2.ground_m, g2.ground_below_m) == ("unknown", None, pytest.approx(0.3))
    assert g2.overhang == "unknown" and g2.clearance_m == pytest.approx(0.1)  # at least
    # A contact from above inside column 0, a little below the cell face, refines the ground.
    refined = column_terrain(cells, 0, 0, [(0.52, -0.12, 0.187)])
    assert refined.ground_m == pytest.approx(0.187) and refined.refined_by_contact
    data = terrain_to_dict(cells.grid, terrain(cells), "hand-built")
    assert data["format"] == "hapex-terrain" and len(data["columns"]) == 3
    assert data["summary"]["ground"] == {"surface": 1, "below_grid": 1, "unknown": 1}
    json.dumps(data)


def test_hapex_terrain_reads_any_map(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from hapex import mapio

    mapio.save_map(_hand_built(), tmp_path / "map.json")
    assert main(["terrain", str(tmp_path / "map.json"), "--out", str(tmp_path / "t.json")]) == 0
    data = json.loads((tmp_path / "t.json").read_text())
    assert [c["ground"] for c in data["columns"]] == ["surface", "below_grid", "unknown"]
    (tmp_path / "bad.json").write_text("{")
    assert main(["terrain", str(tmp_path / "bad.json")]) == 2
    assert "hapex: map" in capsys.readouterr().err


def test_a_point_on_a_corner_offers_the_four_columns_with_the_tip_inside_each() -> None:
    g = grid((10, 10, 6))
    corner = (0.78, 0.0)  # x and y both on cell boundaries
    cands = descent_candidates(g, corner, frozenset(g.indices()), 0.006)
    assert sorted(c.column for c in cands) == [(4, 2), (4, 3), (5, 2), (5, 3)]
    for c in cands:
        lo_y = g.origin_m[1] + c.column[0] * g.cell_size_m
        lo_x = g.origin_m[0] + c.column[1] * g.cell_size_m
        assert lo_x + 0.008 < c.line_m[0] < lo_x + g.cell_size_m - 0.008
        assert lo_y + 0.008 < c.line_m[1] < lo_y + g.cell_size_m - 0.008
        assert np.hypot(c.line_m[0] - 0.78, c.line_m[1]) < 0.013  # (radius + 3 mm) * sqrt 2
    assert descent_candidates(g, (0.3, 0.0), frozenset(g.indices()), 0.006) == []


def test_requests_are_answered_from_the_near_face_outwards_nearest_next() -> None:
    g = grid((10, 10, 6))
    pts = [(0.93, 0.2), (0.63, 0.01), (0.90, -0.2), (0.66, 0.05)]
    assert order_requests(g, pts) == [1, 3, 0, 2]


def test_the_need_planner_never_probes_a_cell_from_a_launch_whose_resting_stick_is_in_it() -> None:
    """A launch whose pose at rest (the reach table's, the tip at its centre) puts the stick in
    the target cannot be reached before the target is known free: the probe comes from the
    other free neighbour (at 35 down, 60 right the stick at rest trails over the cell beside
    it; that probe was chosen and its transit refused)."""
    from hapex.core.need_planner import NeedPlanner
    from hapex.core.sweep import Sweep

    g = GridSpec((2, 1, 2), 0.1, (0.5, -0.1, 0.0))
    target, beside, behind = (1, 0, 1), (0, 0, 1), (1, 0, 0)

    class Sweeps:
        def probe(self, launch, target):  # type: ignore[no-untyped-def]
            return Sweep(frozenset({launch, target}))

        def from_front(self, target):  # type: ignore[no-untyped-def]
            return Sweep(frozenset({target}))

        def line(self, seed, p_from, p_to, open_cells=frozenset()):  # type: ignore[no-untyped-def]
            at = g.index_of(p_from)
            return Sweep(frozenset({at, target}) if at == beside else frozenset({at}))

    m = ExplorationMap(g)
    for c in (beside, behind, (0, 0, 0)):
        m.classify(c, CellState.FREE)
    planner = NeedPlanner(g, Sweeps(), needs={target})
    step = planner.next(m, beside, frozenset(g.indices()))
    assert step is not None and step.target == target
    assert step.path[-1] == behind  # not from `beside`, where the tip already is


# -- on the rig --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def steps_run():  # type: ignore[no-untyped-def]
    """One run of the tool's own request answering (every stick direction, the probe rule)
    over the steps world: free floor, the low step, the high step; every firmware cycle of its
    descents watched (tests.probe_helpers.py)."""
    from hapex.runtime.probe_directions import DirectionalProber
    from tests.probe_helpers import DescentWatch, probe_passes, watch_descents

    g = grid(SHAPE)
    world = load_world(STEPS)
    rig, clock = make_rig(world, g)
    dp = DirectionalProber(rig, g, probe_passes(SHAPE), ExplorationMap(g))
    watch = DescentWatch()
    watch_descents(rig, dp.probers, watch)
    points = [(0.69, -0.13), (0.69, 0.0), (0.69, 0.11)]  # floor, low step, high step

    async def body():  # type: ignore[no-untyped-def]
        async with rig:
            return [await dp.answer(p, i) for i, p in enumerate(points)]

    answers = clock.run(body())
    return g, world, rig, dp, answers, watch


def test_over_boxes_the_top_within_a_centimetre_over_free_floor_none(steps_run) -> None:  # type: ignore[no-untyped-def]
    g, world, rig, dp, (floor, low, high), _watch = steps_run
    assert floor.elevation_m is None and floor.reason is ProbeReason.NO_CONTACT, floor.detail
    assert floor.lowest_m is not None and floor.lowest_m < g.origin_m[2] + 0.01
    assert low.reason is ProbeReason.CONTACT and abs(low.elevation_m - LOW_TOP_M) < 0.01
    assert high.reason is ProbeReason.CONTACT and abs(high.elevation_m - HIGH_TOP_M) < 0.01
    # every contact kept with its tip position; the descents' contacts are over the boxes,
    # each top felt twice: at two directions that agree, or by the same stick 1 cm further
    # back (a tilted stick's contact alone may be its side's: hapex.core.tip_evidence)
    descents = [c for c in dp.contact_points if c.kind == "descent"]
    assert len(descents) == 4
    assert all(abs(c.tip_m[0] - 0.69) < 0.016 for c in descents), descents
    for a in (low, high):
        assert a.confirmed_by and "confirmed" in a.detail, a.detail
    assert rig.sim is not None
    from hapex.sim.audit import arm_world_contacts

    assert arm_world_contacts(model(), (p.q_rad for p in rig.executor.trajectory), world) == []


def test_the_descent_enters_no_cell_not_known_free_but_its_columns_next(steps_run) -> None:  # type: ignore[no-untyped-def]
    """At every firmware cycle of every descent, at the direction it was made at."""
    g, _world, _rig, dp, answers, watch = steps_run
    assert watch.cycles > 100  # the descents were watched
    assert watch.violations == []
    # the columns each request may descend in: the point's, and those within the tip's radius
    # of it ((0.69, 0.0) lies on a column edge; the two descents that confirm its top may use
    # either)
    columns = {
        c.column
        for a in answers
        for c in descent_candidates(g, a.at_m, frozenset(g.indices()), dp.tip_radius_m)
    }
    for direction, cols in watch.columns.items():
        assert cols <= columns, (direction, cols)  # the tip left known-free space only there
    # the probe rule held for every probe and descent: the directions used allow them
    from hapex.core.probe_options import tool_rule

    rule = tool_rule(profile().tool)
    for k in set(dp.directions_used):
        axis = dp.passes[k].model.exploring_rotation()[:, 2]
        assert rule.allows(axis, np.array([0.0, 0.0, -1.0]))


def _probe_cli(tmp: Path, name: str, at: str, *extra: str) -> dict:
    out = tmp / name
    # 4x4x3 (x 0.60..0.84, y -0.12..0.12): each run builds every direction's reach table.
    code = main(
        ["probe", "--at", at, "--grid", "4x4x3", "--fast", "--world", STEPS, "--json",
         "--out", str(out), "--no-record", *extra]
    )  # fmt: skip
    assert code == 0
    return json.loads((out / "summary.json").read_text())


def test_a_second_request_next_to_the_first_costs_fewer_cells_with_map(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    first = _probe_cli(tmp_path, "one", "0.75,-0.1")
    line = capsys.readouterr().out.strip().splitlines()[-1]
    last = json.loads(line)
    for key in ("at_m", "elevation_m", "reason", "cells_explored", "grid_cells", "contacts",
                "sim_time_s", "wall_time_s", "map"):  # fmt: skip
        assert key in last
    assert last["grid_cells"] == 48 and last["cells_explored"] == first["cells_explored"] > 0
    assert first["reason"] == "no_contact_above_grid_bottom"
    second = _probe_cli(tmp_path, "two", "0.75,-0.08", "--map", first["map"])
    assert second["reason"] == "no_contact_above_grid_bottom"
    assert second["cells_explored"] < first["cells_explored"]
    # the run folder holds the terrain, the contact points and the map it started from
    run = tmp_path / "two"
    terrain_data = json.loads((run / "terrain.json").read_text())
    assert terrain_data["format"] == "hapex-terrain" and "terrain" in second
    with open(run / "contact_points.csv") as f:
        assert next(csv.reader(f))[:3] == ["t_s", "kind", "request"]
    from hapex import mapio

    before, after = mapio.load_map(Path(first["map"])), mapio.load_map(Path(second["map"]))
    for idx, st, _ in before.items():
        assert after.state(idx) is st or st is CellState.UNKNOWN


def test_probe_user_errors_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["probe", "--at", "0.1,0.0", "--fast"]) == 2
    assert "outside the grid" in capsys.readouterr().err
    assert main(["probe", "--at", "zero,1", "--fast"]) == 2
    assert main(["probe", "--fast"]) == 2
    other = tmp_path / "map.json"
    from hapex import mapio

    mapio.save_map(ExplorationMap(grid((3, 3, 3))), other)
    assert main(["probe", "--at", "0.7,0.0", "--fast", "--map", str(other)]) == 2
    assert "is for" in capsys.readouterr().err
    (tmp_path / "pts.txt").write_text("0.7, 0.0\nnot a point\n")
    assert main(["probe", "--at-file", str(tmp_path / "pts.txt"), "--fast"]) == 2
    assert "line 2" in capsys.readouterr().err


def test_profile_is_the_sim_profile() -> None:
    assert profile().name == "sim"


def test_the_python_api_dry_run_plans_each_request_and_refuses_bad_points() -> None:
    from hapex.api import probe
    from hapex.errors import UserError

    run = probe([(0.69, 0.0), (0.63, 0.11)], grid="6x6x4", world=STEPS, dry_run=True)
    assert run.map is None and run.summary["order"] == [1, 0]
    assert [p["column"] for p in run.summary["plans"]] == [[4, 0], [3, 1]]  # answering order
    with pytest.raises(UserError):
        probe((0.2, 0.0), grid="6x6x4", dry_run=True)
    with pytest.raises(UserError):
        probe([(0.7,)], grid="6x6x4", dry_run=True)  # type: ignore[list-item]


def test_hapex_probe_is_the_python_api() -> None:
    import hapex
    from hapex.api import ProbeRun, probe

    assert hapex.probe is probe and hapex.ProbeRun is ProbeRun
