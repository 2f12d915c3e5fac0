"""The stick's direction chosen per probe, probes grouped by direction, the probe rule, and the
ground-truth oracle (issue 10), on the simulated rig and the SimClock, small grids."""

from __future__ import annotations

import math
from dataclasses import replace
from functools import lru_cache

import numpy as np
import pytest
from simrig import make_rig, model, profile, ready_q, record_firmware, true_q

from hapex.core.directions import Direction, ProbeKind, angle_deg, probe_kind
from hapex.core.grid import CellState, GridSpec, Index
from hapex.core.kinematics import ArmModel
from hapex.core.map import Classification, ExplorationMap, MapChange, Reason
from hapex.core.oracle import oracle
from hapex.core.planners import make_planner
from hapex.core.probe_options import ProbeRule
from hapex.core.reach import compute_reach
from hapex.core.world import Box, World
from hapex.runtime.direction_setup import direction_seed, probe_rule
from hapex.runtime.explorer import ExploreResult
from hapex.runtime.passes import Pass, explore_passes
from hapex.sim.audit import arm_world_contacts

FRONT = (30.0, 30.0)  # from the front, tilted down: every grid axis a lateral probe
ABOVE = (50.0, 30.0)  # from above, tilted
LEVEL = (0.0, 45.0)  # level, from the right side


def test_probe_rule_lateral_axial_and_the_band_between() -> None:
    axis = np.array([1.0, 0.0, 0.0])
    assert probe_kind(axis, np.array([0.0, 1.0, 0.0]), 40.0, 10.0) is ProbeKind.LATERAL
    assert probe_kind(axis, np.array([1.0, 0.0, 0.0]), 40.0, 10.0) is ProbeKind.AXIAL
    tilted = np.array([math.cos(math.radians(30)), math.sin(math.radians(30)), 0.0])
    assert probe_kind(axis, tilted, 40.0, 10.0) is None  # 30 deg: neither bends nor pushes
    assert probe_kind(axis, -axis, 40.0, 10.0) is None  # backwards: the tool leads
    # The profile's own direction (15 down, 30 left) is 33 deg off a move along x: refused.
    d = Direction(15.0, 30.0)
    assert angle_deg(d.axis, np.array([1.0, 0.0, 0.0])) == pytest.approx(33.2, abs=0.1)
    rule = probe_rule(profile())
    assert rule.refusal(d.axis, np.array([1.0, 0.0, 0.0])) is not None
    assert rule.allows(Direction(*FRONT).axis, np.array([1.0, 0.0, 0.0]))
    assert rule.allows(Direction(*ABOVE).axis, np.array([0.0, 0.0, -1.0]))


def test_direction_rotation_matches_the_profiles_exploring_rotation() -> None:
    d = Direction(profile().tool.pitch_deg, profile().tool.yaw_deg, profile().tool.roll_deg)
    np.testing.assert_allclose(d.rotation(), model().exploring_rotation(), atol=1e-12)


# -- exploring by direction on small worlds --------------------------------------------------


def small_grid() -> GridSpec:
    """3 wide, 3 high, 2 deep, from 0.66 m ahead and 4 cm below the base (well in reach from
    every direction used here)."""
    return GridSpec.placed((3, 3, 2), 0.06, 0.66, -0.04)


@lru_cache(maxsize=64)
def direction_pass_or_none(g: GridSpec, pitch_yaw: tuple[float, float]) -> Pass | None:
    """The direction's model and reach table on ``g``; None when the arm reaches no cell
    of it at that direction."""
    prof = profile()
    tool = prof.tool.at_orientation(pitch_yaw[0], pitch_yaw[1], 0.0)
    m = ArmModel.from_profile(replace(prof, tool=tool))
    seed = direction_seed(m, model(), g, np.asarray(prof.ready_rad))
    if seed is None:
        return None
    p = Pass(m, compute_reach(m, g, seed))
    return p if p.reach.in_reach_count else None


def direction_pass(g: GridSpec, pitch_yaw: tuple[float, float]) -> Pass:
    p = direction_pass_or_none(g, pitch_yaw)
    assert p is not None
    return p


def explore_by_direction(
    world: World, g: GridSpec, dirs: list[tuple[float, float]], rule: ProbeRule | None = None
) -> tuple[ExplorationMap, dict[Index, tuple[float, float]], list[np.ndarray]]:
    """Explore ``world`` with the given candidate directions (and ``rule``, the profile's by
    default); return the map, the direction each cell was classified at, and the true joint
    path."""
    rig, clock = make_rig(world, g)
    passes = [direction_pass(g, d) for d in dirs]
    cells = ExplorationMap(g)
    by_axis = {tuple(np.round(p.table.axis, 6)): d for p, d in zip(passes, dirs, strict=True)}
    at: dict[Index, tuple[float, float]] = {}
    path: list[np.ndarray] = []
    record_firmware(rig, lambda: path.append(true_q(rig)))

    def journal(c: MapChange) -> None:
        if not isinstance(c, Classification):
            return  # contact candidates: no cell classified
        axis = tuple(np.round(rig.model.exploring_rotation()[:, 2], 6))
        at[c.index] = by_axis.get(axis, (float("nan"), float("nan")))

    async def main() -> None:
        async with rig:
            await explore_passes(
                rig,
                g,
                lambda: make_planner("sweep", g, 0),
                passes,
                cells,
                journal,
                None,
                True,
                rule=rule or probe_rule(profile()),
            )

    clock.run(main())
    return cells, at, path


def _box(g: GridSpec, cells: list[Index], below_floor: bool = True) -> Box:
    """One box over the given cells (their bounding box), down through the floor."""
    lo = np.min([g.cell_bounds_m(i)[0] for i in cells], axis=0)
    hi = np.max([g.cell_bounds_m(i)[1] for i in cells], axis=0)
    if below_floor:
        lo[2] = -0.40
    return Box(tuple(lo), tuple(hi))


def test_a_cell_behind_a_box_is_reached_from_above() -> None:
    """A box fills the two lower rows of the near layer. From the front the stick of a probe
    into the middle cell behind it would lie across the box; from above it leaves through the
    free cells over it."""
    g = small_grid()
    world = World("box in front", (_box(g, [(0, 0, 0), (2, 1, 0)]),))
    behind = (1, 1, 1)
    front_only, _, _ = explore_by_direction(world, g, [FRONT])
    assert front_only.state(behind) is CellState.BLOCKED
    assert front_only.reason(behind) is Reason.NO_SAFE_APPROACH
    cells, at, path = explore_by_direction(world, g, [FRONT, ABOVE])
    assert cells.state(behind) is CellState.FREE
    assert at[behind] == ABOVE
    _assert_complete(world, g, [FRONT, ABOVE], cells)
    # Nothing against the truth, and the arm never touched the box.
    for i in g.indices():
        truly = world.occupies(*g.cell_bounds_m(i))
        assert not (cells.state(i) is CellState.FREE and truly)
        assert not (cells.state(i) is CellState.OCCUPIED and not truly)
    assert arm_world_contacts(model(), path, world, every=5) == []


def test_a_cell_under_an_overhang_is_reached_from_the_side() -> None:
    """A shelf fills the top row of both layers. Tilted down from the front, the stick of a
    probe under the shelf's back half would rise into the shelf; held level and turned, from
    the side, it stays under it."""
    g = small_grid()
    world = World("shelf", (_box(g, [(0, 2, 0), (2, 2, 1)], below_floor=False),))
    under = (1, 1, 1)
    cells, at, path = explore_by_direction(world, g, [FRONT, LEVEL])
    assert cells.state(under) is CellState.FREE
    assert at[under] == LEVEL
    assert all(cells.state((w, 2, d)) is not CellState.FREE for w in range(3) for d in range(2))
    assert arm_world_contacts(model(), path, world, every=5) == []
    _assert_complete(world, g, [FRONT, LEVEL], cells)


def _assert_complete(
    world: World,
    g: GridSpec,
    dirs: list[tuple[float, float]],
    cells: ExplorationMap,
    rule: ProbeRule | None = None,
) -> None:
    """Everything the oracle (ground truth, the same directions and rule) could classify, the
    run did, and nothing against the truth; what is left is blocked with a reason."""
    prof = profile()
    truth = oracle(
        g,
        world,
        [direction_pass(g, d).table for d in dirs],
        rule or probe_rule(prof),
        prof.body.min_m,
        prof.body.max_m,
        model().body_exempt_capsules(),
    )
    completeness, missed = truth.completeness(cells)
    assert completeness >= 0.98, missed
    assert truth.against_truth(cells) == []
    for i in g.indices():
        if cells.state(i) is CellState.BLOCKED:
            assert cells.reason(i) in (Reason.NO_SAFE_APPROACH, Reason.ENCLOSED)


def test_the_oracle_marks_shadowed_cells_probeable_only_where_a_direction_has_a_probe() -> None:
    g = small_grid()
    world = World("box in front", (_box(g, [(0, 0, 0), (2, 1, 0)]),))
    prof = profile()
    front = direction_pass(g, FRONT).table
    above = direction_pass(g, ABOVE).table
    rule = ProbeRule(40.0, 10.0)
    body = (prof.body.min_m, prof.body.max_m, model().body_exempt_capsules())
    one = oracle(g, world, [front], rule, *body)
    two = oracle(g, world, [front, above], rule, *body)
    assert (1, 1, 1) not in one.probeable
    assert (1, 1, 1) in two.probeable and two.how[(1, 1, 1)][0] == 1
    assert one.probeable <= two.probeable
    # Occupied cells facing free space are probe-able (a bump classifies them).
    assert (1, 1, 0) in two.probeable


def test_oracle_report_keys_for_the_bench() -> None:
    from hapex.runtime.bench_oracle import oracle_report

    g = small_grid()
    world = World("box in front", (_box(g, [(0, 0, 0), (2, 1, 0)]),))
    prof = profile()
    truth = oracle(
        g,
        world,
        [direction_pass(g, FRONT).table],
        probe_rule(prof),
        prof.body.min_m,
        prof.body.max_m,
        model().body_exempt_capsules(),
    )
    empty_map = ExplorationMap(g)
    rep = oracle_report(truth, empty_map)
    assert rep["oracle_probeable"] == len(truth.probeable) > 0
    assert rep["completeness"] == 0.0  # nothing classified yet
    assert len(rep["missed_cells"]) == len(truth.probeable)
    assert rep["against_truth"] == []


def test_workspace_reports_reach_per_candidate_direction(
    capsys: pytest.CaptureFixture[str],
) -> None:
    import json

    from hapex.cli.app import main

    assert main(["workspace", "--grid", "4x3x2", "--json"]) == 0
    data = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    names = [d["name"] for d in data["directions"]]
    assert len(names) + data["directions_unseeded"] == 1 + len(
        profile().tool.extra_orientations_deg
    )
    assert names[0].startswith("from the front (15 down, 30 left)")
    assert data["directions"][0]["in_reach"] == data["in_reach"]
    assert data["in_reach"] <= data["in_reach_any"] <= 24


def test_a_contact_after_the_move_was_extended_marks_the_cell_the_tip_is_in() -> None:
    """The probe into (0, 0, 1) is extended towards (0, 0, 2) 3 cm before the tip reaches the
    centre of (0, 0, 1); the box sits in the far half of (0, 0, 1). The contact is in
    (0, 0, 1), so that cell is occupied (not the extension's target), and the retract backs
    out with the stick allowed in both cells it may still be in."""

    from hapex.runtime.explorer import Explorer

    s = profile().grid.cell_size_m
    g = GridSpec.placed((1, 1, 3), s, 0.60, -0.10 + s, center_y_m=-s / 2)
    lo, hi = g.cell_bounds_m((0, 0, 1))
    box = Box((lo[0] + s / 2 - 0.01, lo[1], lo[2]), hi, "far half")
    world = World("far half", (box,))
    assert not world.occupies(*g.cell_bounds_m((0, 0, 2)))
    rig, clock = make_rig(world, g)
    ex = Explorer(rig, g, make_planner("sweep", g, 0), compute_reach(model(), g, ready_q()))
    ex.probe_rule = None  # probes along x at the profile's direction (33 deg off the stick)

    async def main() -> None:
        async with rig:
            await ex.run()

    clock.run(main())
    assert ex.map.state((0, 0, 0)) is CellState.FREE
    assert ex.map.state((0, 0, 1)) is CellState.OCCUPIED
    assert ex.map.state((0, 0, 2)) is not CellState.OCCUPIED
    assert ex.result.contacts == 1 and ex.result.contacts_outside_target == 0


def test_every_explorer_applies_the_profiles_probe_rule_unless_told_otherwise() -> None:
    """At the profile's own direction (15 down, 30 left) a move along x is 33 deg off the
    stick: an explorer built with no rule, and explore_passes given none, refuse it."""
    from hapex.runtime.explorer import Explorer

    g = GridSpec.placed((1, 1, 2), profile().grid.cell_size_m, 0.66, -0.04)
    reach = compute_reach(model(), g, ready_q())
    assert all(reach.is_in_reach(i) for i in g.indices())
    rig, clock = make_rig(World("empty", ()), g)
    ex = Explorer(rig, g, make_planner("sweep", g, 0), reach)
    assert ex.probe_rule == probe_rule(profile())
    cells = ExplorationMap(g)

    async def main() -> None:
        async with rig:
            await explore_passes(
                rig,
                g,
                lambda: make_planner("sweep", g, 0),
                [Pass(model(), reach)],
                cells,
                None,
                None,
                True,
            )

    clock.run(main())
    # Both cells lie along x from the only launch points: nothing may be probed.
    assert [cells.state(i) for i in g.indices()] == [CellState.BLOCKED] * 2
    assert rig.executor.tool_path_m == 0.0


def test_an_axial_probe_straight_forward_where_no_lateral_one_is_allowed() -> None:
    """Two cells in a row along x, a box filling the far one. At the profile's direction
    (33 deg off x) the rule refuses every probe; the stick held straight forward (a grid-axis
    direction) pushes along its own axis: the near cell is found free and the far one occupied
    by an axial contact (the 4 N threshold, not the 2 N lateral one). The grid sits far enough
    ahead for the wrist to stay clear of the body with the stick straight forward."""
    g = GridSpec.placed((1, 1, 2), profile().grid.cell_size_m, 0.60, 0.14, center_y_m=-0.15)
    lo, hi = g.cell_bounds_m((0, 0, 1))
    world = World("far cell", (Box(tuple(lo), tuple(hi), "box"),))
    rig, clock = make_rig(world, g)
    passes = [Pass(model(), compute_reach(model(), g, ready_q())), direction_pass(g, (0.0, 0.0))]
    forward = passes[1].table.axis
    assert probe_kind(forward, np.array([1.0, 0.0, 0.0]), 40.0, 10.0) is ProbeKind.AXIAL
    cells = ExplorationMap(g)

    async def main() -> ExploreResult:
        async with rig:
            return await explore_passes(
                rig,
                g,
                lambda: make_planner("sweep", g, 0),
                passes,
                cells,
                None,
                None,
                True,
            )

    result = clock.run(main())
    assert cells.state((0, 0, 0)) is CellState.FREE
    assert cells.state((0, 0, 1)) is CellState.OCCUPIED
    assert result.contacts == 1 and result.contacts_outside_target == 0
    rec = result.contact_records[0]
    assert rec.cell == (0, 0, 1)
    c = rig.profile.contact
    assert rec.peak_axial_n > c.axial_threshold_n and rec.first_lateral_n <= c.lateral_threshold_n


def test_learnable_within_the_oracle_and_the_dense_bound_finds_the_shadowed_cell() -> None:
    """With the front direction alone the cell behind the box is not probe-able; the
    learnable oracle (knowledge grown only by probes) is within the full-knowledge one, and
    the dense upper bound (directions over the hemisphere, several IK seeds) finds a probe of
    the shadowed cell from some other direction."""
    from hapex.core.oracle import learnable, reachable_free
    from hapex.core.oracle_dense import Stage, dense_verdicts

    g = small_grid()
    world = World("box in front", (_box(g, [(0, 0, 0), (2, 1, 0)]),))
    prof = profile()
    front = direction_pass(g, FRONT)
    body = (prof.body.min_m, prof.body.max_m, model().body_exempt_capsules())
    full = oracle(g, world, [front.table], ProbeRule(40.0, 10.0), *body)
    learn = learnable(g, world, [front.table], ProbeRule(40.0, 10.0), *body)
    assert learn.probeable <= full.probeable
    assert (1, 1, 1) not in full.probeable
    free = reachable_free(g, full.occupied)
    (v,) = dense_verdicts(
        model(),
        g,
        full.occupied,
        free,
        [(1, 1, 1)],
        ProbeRule(40.0, 10.0),
        prof.body.min_m,
        prof.body.max_m,
        [ready_q()],
        {i: [q] for i in g.indices() if (q := front.reach.q_of(i)) is not None},
    )
    assert v.stage is Stage.PROBEABLE and v.how is not None
    d, launch = v.how
    assert launch in free and d.pitch_deg > 0.0  # from above the box
