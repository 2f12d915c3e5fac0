"""``hapex probe`` over boxes whose tops the cell map cannot hold (issue 15): the family of box
worlds, the stick's direction chosen per request, a box top in the upper part of a cell with
the box filling the cells around the column, and a box reaching into the grid's top layer."""

from __future__ import annotations

import pytest

from hapex.core.descent import ProbeReason, descent_candidates
from hapex.core.grid import CellState
from hapex.core.map import ExplorationMap
from hapex.core.world import Box, World
from hapex.runtime.probe_directions import (
    DirectionalProber,
    direction_deg,
    reachable_depth_m,
)
from hapex.sim.box_worlds import box_world, top_at, world_toml
from tests.probe_helpers import DescentWatch, probe_passes, watch_descents
from tests.simrig import grid, make_rig, model

SHAPE = (6, 6, 4)  # cells: x 0.60 + 0.06 d, y -0.18 + 0.06 w, z -0.10 + 0.06 h


def passes():  # type: ignore[no-untyped-def]
    return probe_passes(SHAPE)


def test_the_family_has_known_answers_of_every_kind() -> None:
    g = grid(SHAPE)
    ox, oy, oz = g.origin_m
    s = g.cell_size_m
    kinds: set[str] = set()
    for seed in range(12):
        world, requests = box_world(g, seed)
        assert world == box_world(g, seed)[0]  # deterministic
        for b in world.boxes:  # within the grid's footprint, standing below it
            assert ox - 1e-9 <= b.min_m[0] and b.max_m[0] <= ox + g.shape[2] * s + 1e-9
            assert oy - 1e-9 <= b.min_m[1] and b.max_m[1] <= oy + g.shape[0] * s + 1e-9
            assert b.min_m[2] < oz < b.max_m[2] <= oz + g.shape[1] * s
        for r in requests:
            assert r.top_m == top_at(world, *r.at_m)
            if r.top_m is None:
                kinds.add("floor")
                continue
            k, frac = divmod((r.top_m - oz) / s, 1.0)
            kinds.add("top layer" if k == g.shape[1] - 1 else ("upper" if frac >= 0.5 else "lower"))
        assert 'name = "boxes-' in world_toml(world)
    assert kinds == {"floor", "top layer", "upper", "lower"}


def _surrounded() -> tuple[ExplorationMap, object]:
    """The column (1, 2) with its cells at level 3 and below occupied all around (a box top in
    the upper part of cell level 3), free above."""
    g = grid(SHAPE)
    cells = ExplorationMap(g)
    for w in range(0, 3):
        for d in range(1, 4):
            for h in range(6):
                if (w, d) != (1, 2):
                    cells.classify((w, h, d), CellState.OCCUPIED if h <= 3 else CellState.FREE)
    for h in (4, 5):
        cells.classify((1, h, 2), CellState.FREE)
    return cells, g


def test_the_direction_whose_stick_leaves_the_column_above_its_neighbours_gets_deepest() -> None:
    cells, g = _surrounded()
    top_of_level_3 = g.origin_m[2] + 4 * g.cell_size_m
    depth = {}
    for k, p in enumerate(passes()):
        from hapex.core.sweep import SweepCache

        plans = descent_candidates(g, (0.75, -0.09), p.in_reach, 0.006)
        if plans:
            sweeps = SweepCache(p.model, g, p.reach.q_of)
            depth[k] = reachable_depth_m(plans[0], sweeps, cells, p.in_reach)
    # The profile's own direction (15 degrees down) cannot get its tip 1 cm into the cell
    # without its stick entering the occupied cells behind; a steeper one reaches the centre.
    assert depth[0] > top_of_level_3 - 0.01
    best = min(depth, key=depth.__getitem__)
    assert depth[best] <= top_of_level_3 - 0.025
    assert direction_deg(passes()[best].model)[0] >= 30.0


@pytest.fixture(scope="module")
def hard_run():  # type: ignore[no-untyped-def]
    """Top in the upper part of a cell with the box all around the column and in front of it;
    a box reaching into the top layer (no cell of its column can be entered free). One run,
    every firmware cycle of its descents watched."""
    world = World(
        "hard",
        (
            Box((0.66, -0.18, -0.40), (0.84, 0.0, 0.125), "upper"),  # cell 0.08..0.14
            Box((0.66, 0.06, -0.40), (0.78, 0.18, 0.245), "tall"),  # top cell 0.20..0.26
        ),
    )
    g = grid(SHAPE)
    rig, clock = make_rig(world, g)
    dp = DirectionalProber(rig, g, passes(), ExplorationMap(g))
    for pr in dp.probers:
        pr.record_free = True  # the contactless moves recorded (no change to the answers)
    watch = DescentWatch()
    watch_descents(rig, dp.probers, watch)
    points = [(0.75, -0.09), (0.72, 0.15)]

    async def body():  # type: ignore[no-untyped-def]
        async with rig:
            return [await dp.answer(p, i) for i, p in enumerate(points)]

    return world, rig, dp, clock.run(body()), watch


def test_box_tops_the_cells_cannot_hold_are_measured(hard_run) -> None:  # type: ignore[no-untyped-def]
    world, rig, _dp, (upper, tall), _watch = hard_run
    assert upper.reason is ProbeReason.CONTACT, upper.detail
    assert upper.elevation_m == pytest.approx(0.125, abs=0.01)
    assert tall.reason is ProbeReason.CONTACT, tall.detail
    assert tall.elevation_m == pytest.approx(0.245, abs=0.01)
    from hapex.sim.audit import arm_world_contacts

    assert arm_world_contacts(model(), (p.q_rad for p in rig.executor.trajectory), world) == []


def test_the_runs_contactless_moves_are_recorded_and_prove_no_box_free(hard_run) -> None:  # type: ignore[no-untyped-def]
    """Every direction's prober records its probes' and transits' stick poses into the one
    FreeSweeps of the run (hapex.runtime.prober_fan); no point of the world's boxes' faces
    inside the grid (a 3 mm lattice) lies in what they prove free."""
    import numpy as np

    world, _rig, dp, _answers, _watch = hard_run
    free = dp.probers[0].free
    assert all(p.free is free for p in dp.probers)
    assert len(free.pieces) > 100
    g = grid(SHAPE)
    lo_g = np.asarray(g.origin_m)
    hi_g = lo_g + np.array([g.shape[2], g.shape[0], g.shape[1]]) * g.cell_size_m
    points = []
    for box in world.boxes:
        lo, hi = np.maximum(box.min_m, lo_g), np.minimum(box.max_m, hi_g)
        axes = [np.arange(lo[k], hi[k] + 1e-9, 0.003) for k in range(3)]
        for k in range(3):
            for face in (lo[k], hi[k]):
                grid_k = np.meshgrid(*[[face] if j == k else axes[j] for j in range(3)])
                points.append(np.stack([c.ravel() for c in grid_k], axis=1))
    pts = np.vstack(points)
    assert len(pts) > 5000
    assert not free.covers_points(pts).any()


def test_every_direction_the_descents_use_enters_only_its_columns_next_cell(hard_run) -> None:  # type: ignore[no-untyped-def]
    """The descent's rule at every firmware cycle, at each direction the answers used (more
    than one here: the upper top needs a steeper stick than the profile's)."""
    _world, _rig, dp, answers, watch = hard_run
    assert watch.violations == []
    assert len(watch.columns) >= 2, watch.columns  # descents at two directions or more
    g = grid(SHAPE)
    # the columns each request may descend in (the point's, and those within the tip's
    # radius of it: (0.72, 0.15) lies on a column edge)
    columns = {
        c.column
        for a in answers
        for c in descent_candidates(g, a.at_m, frozenset(g.indices()), dp.tip_radius_m)
    }
    for direction, cols in watch.columns.items():
        assert cols <= columns, (direction, cols)


def test_the_tool_turns_in_place_where_a_single_joint_move_crosses_the_robot_body() -> None:
    """From 30 degrees down, 30 left to 35 down, 60 right in front of the near face's middle
    (6x6x4, nothing known): the one joint move to the reach table's pose in front of that cell
    swept the stick through the robot's body (BENCHMARKS.md 6b); turned in steps with the tip
    held, every joint move of the turn passes the whole-path check, and it ends at the new
    direction with the tip where it was."""
    import numpy as np

    from hapex.core.approach import check_joint_path
    from hapex.runtime.probe_turn import joint_legs, turn_poses

    ps = passes()
    g = grid(SHAPE)
    rig, _clock = make_rig(grid_spec=g)
    by_dir = {direction_deg(p.model): p for p in ps}
    old, new = by_dir[(30.0, 30.0)], by_dir[(35.0, -60.0)]
    mid = (2, 2, 0)  # the near face's middle
    front = np.asarray(g.center_m(mid)) - np.array([g.cell_size_m, 0.0, 0.0])
    q_old = old.model.ik_tip(front, old.reach.q_of(mid)).q
    q_new = new.model.ik_tip(front, new.reach.q_of(mid)).q
    assert not check_joint_path(new.model, rig.scene, q_old, q_new).ok
    poses = turn_poses(old.model, front, q_old, new.model)
    assert poses is not None
    legs, why = joint_legs(new.model, rig.scene, q_old, poses)
    assert legs, why
    q = q_old
    for leg in legs:
        assert check_joint_path(new.model, rig.scene, q, leg).ok
        q = leg
    assert np.linalg.norm(new.model.fk_tip(q)[:3, 3] - front) < 1e-3
    axis = new.model.fk_tip(q)[:3, 2]
    assert float(axis @ new.model.exploring_rotation()[:, 2]) > np.cos(np.radians(1.0))


def test_a_contact_of_the_sticks_side_is_not_taken_for_the_terrain() -> None:
    """Over bare floor with a thin pillar 2.6 cm behind the point, in the column's own cells
    off the tip's line: a stick trailing over the pillar touches its top with its side while
    the tip hangs over the floor (one direction alone answered -0.035 m, the pillar's top less
    the stick's rise). Each direction trailing that way touches at another height, each lower
    one showing the higher was the side's; no contact is taken for the terrain, and the
    descents' contact points are not the surface's."""
    world = World("pillar", (Box((0.7805, 0.011, -0.40), (0.7885, 0.019, -0.02), "pillar"),))
    g = grid(SHAPE)
    rig, clock = make_rig(world, g)
    dp = DirectionalProber(rig, g, passes(), ExplorationMap(g))
    at = (0.81, 0.03)
    assert top_at(world, *at) is None  # floor under the point

    async def body():  # type: ignore[no-untyped-def]
        async with rig:
            return await dp.answer(at, 0)

    ans = clock.run(body())
    assert ans.reason is not ProbeReason.CONTACT, (ans.elevation_m, ans.detail)
    assert ans.elevation_m is None
    descents = [c for c in dp.contact_points if c.kind.startswith("descent")]
    assert len(descents) >= 2
    assert all(c.kind == "descent_unconfirmed" for c in descents)
    if ans.reason is ProbeReason.UNCONFIRMED:
        # the bound it gives holds: nothing under the point is higher
        assert ans.lowest_m is not None and ans.lowest_m >= g.origin_m[2]
    from hapex.sim.audit import arm_world_contacts

    assert arm_world_contacts(model(), (p.q_rad for p in rig.executor.trajectory), world) == []


def test_a_stick_left_pressed_at_rest_backs_off_the_way_it_came() -> None:
    """The stick at rest pressed against something its last move met (box family seed 2: it
    came to rest at a launch cell's centre pressed at 2.0 N against a sliver of a box off the
    cell's probe line, and the next move stopped the run, "force while stationary ... before
    the transit moved" or "force still above threshold after retract"). Here: a probe into a
    cell a box fills, stopped on the contact with the stick pressed; it backs off the way the
    probe came, a few millimetres in checked steps, until the force is under the thresholds."""
    import numpy as np

    from tests.probe_helpers import pressed_prober

    g = grid(SHAPE)
    target, launch = (2, 1, 2), (2, 1, 1)
    lo = np.asarray(g.center_m(target)) - g.cell_size_m / 2
    world = World("one", (Box(tuple(lo), tuple(lo + g.cell_size_m), "box"),))
    rig, clock, pr, press = pressed_prober(world, g, SHAPE, launch, target)

    async def body():  # type: ignore[no-untyped-def]
        async with rig:
            out, pressed_at, pressed = await press()
            ok = await pr.ease_off()
            return out, pressed, pressed_at, ok, rig.executor.tip_m()

    out, pressed, pressed_at, ok, end = clock.run(body())
    assert out.contact is not None and pressed  # at rest, still over the thresholds
    assert ok and not rig.monitor.over_threshold
    back = np.asarray(pressed_at) - np.asarray(end)
    towards = np.asarray(pr.center(target)) - np.asarray(pr.center(launch))
    assert 0.0 < float(np.linalg.norm(back)) <= 0.0105
    assert float(back @ towards) > 0.95 * float(np.linalg.norm(back) * np.linalg.norm(towards))
    assert any("backed off" in r for r in pr.result.refusals)


def test_a_contact_whose_back_shift_cannot_be_made_is_checked_forward() -> None:
    """Box family seed 5, (0.8132, 0.1495), a top at 0.1660 m with a box standing behind it
    into the cells its stick crosses: the one contact (50 down, 30 left) could not be checked
    5 mm back (the stick, further back, would cross a cell known occupied, and stopped above
    the contact) and was ``unconfirmed_contact``; the same stick 5 mm forward agrees, and the
    answer is the top."""
    at = (0.8132, 0.1495)
    world, truth, rig, ans = _answer_alone(5, at)
    assert ans.reason is ProbeReason.CONTACT, (ans.detail, ans.attempts)
    assert ans.elevation_m == pytest.approx(truth, abs=0.01)
    details = [str(a["detail"]) for a in ans.attempts]
    assert any("mm back: " in d and "does not agree" in d for d in details), details
    assert any("mm forward" in d and "(agrees)" in d for d in details), details
    from hapex.sim.audit import arm_world_contacts

    assert arm_world_contacts(model(), (p.q_rad for p in rig.executor.trajectory), world) == []


def test_a_shift_whose_line_would_be_moved_into_its_column_is_not_made() -> None:
    """Near a column's edge the descent's line is moved into the column: the line of a point
    shifted back there is no shift along the heading, and is not descended (box family seed 1,
    (0.7719, -0.1273) at 35 down, 60 right: the line 6 mm back was moved across the heading,
    and its contact was taken to agree; seed 10, (0.7321, -0.0838) at 50 down, 30 right). Seed
    10's forward line is a shift; seed 1's is not either (its point is within the margin of two
    of its column's edges)."""
    import numpy as np

    from hapex.core.tip_evidence import is_shift, shift_lines, shift_m

    g = grid(SHAPE)
    every = frozenset(g.indices())
    cases = (((0.7719, -0.1273), (35, -60), False), ((0.7321, -0.0838), (50, -30), True))
    for at, (pitch, yaw), forward_ok in cases:
        p, y = np.radians(pitch), np.radians(yaw)
        axis = np.array([np.cos(p) * np.cos(y), np.cos(p) * np.sin(y), -np.sin(p)])
        s = shift_m(axis)
        assert s is not None
        first = descent_candidates(g, at, every, 0.006)[0].line_m
        back, forward = shift_lines(first, axis, s)
        lines = [c.line_m for c in descent_candidates(g, back, every, 0.006)]
        assert lines and not any(is_shift(first, ln, axis, s) for ln in lines)
        lines = [c.line_m for c in descent_candidates(g, forward, every, 0.006)]
        assert any(is_shift(first, ln, axis, s) for ln in lines) is forward_ok


def test_an_answer_measured_off_the_request_says_where() -> None:
    """Box family seed 22, (0.6604, 0.1575): the point lies 0.4 mm from its column's edge, so
    the descent's line is moved 8.6 mm or more into a column (the tip's radius and 3 mm). The
    answer is the terrain on that line, and says so (on main it said nothing of it); the JSON
    keeps the line."""
    at = (0.6604, 0.1575)
    world, truth, _rig, ans = _answer_alone(22, at)
    assert ans.reason is ProbeReason.CONTACT, (ans.detail, ans.attempts)
    assert ans.line_m is not None and ans.line_m != at
    assert ans.elevation_m == pytest.approx(top_at(world, *ans.line_m), abs=0.01)
    assert ans.elevation_m == pytest.approx(truth, abs=0.01)
    x, y = ans.line_m
    off_mm = 1000 * ((x - at[0]) ** 2 + (y - at[1]) ** 2) ** 0.5
    assert off_mm > 8.5  # the tip's radius and 3 mm from the edge, into either column
    assert f"measured at ({x:.4f}, {y:.4f}), {off_mm:.1f} mm from the request" in ans.detail
    assert ans.to_dict()["line_m"] == [x, y]


def _answer_alone(seed: int, at: tuple[float, float]):  # type: ignore[no-untyped-def]
    """One request of box family ``seed``'s world answered alone on a fresh map: the world,
    the truth at the point, the rig and the answer."""
    g = grid(SHAPE)
    world, requests = box_world(g, seed)
    truth = next(r.top_m for r in requests if r.at_m == at)
    rig, clock = make_rig(world, g)
    dp = DirectionalProber(rig, g, passes(), ExplorationMap(g))

    async def body():  # type: ignore[no-untyped-def]
        async with rig:
            return await dp.answer(at, 0)

    return world, truth, rig, clock.run(body())


def test_a_descent_whose_cell_is_corrected_under_it_measures_the_top_inside_it(
    tmp_path,  # type: ignore[no-untyped-def]
) -> None:
    """Box family seed 21, (0.7473, 0.0354), box1's top at -0.0153 m, 5.3 mm under the centre
    of the column's cell (3, 1, 2), asked as ``hapex probe`` does: the descent passes that
    centre with the tip's sphere 0.7 mm in the top (under the threshold: the cell is free), a
    short move there presses it and the cell is corrected occupied with the tip in it. The
    descent does not go back into it to rest there (on main it did, and every move after that
    was refused: ``no_safe_approach``); the leg whose open cell it is goes on down inside it
    and meets the top."""
    from rich.console import Console

    from hapex.api import probe

    at = (0.7473, 0.0354)
    g = grid(SHAPE)
    world, requests = box_world(g, 21)
    truth = next(r.top_m for r in requests if r.at_m == at)
    path = tmp_path / "world.toml"
    path.write_text(world_toml(world))
    run = probe(
        [at], grid=SHAPE, world=str(path), fast=True, out=tmp_path / "run", record=False,
        console=Console(stderr=True, quiet=True),
    )  # fmt: skip
    (ans,) = run.answers
    assert run.summary["corrections"] >= 1  # the class: a column cell corrected under the tip
    assert ans["reason"] == ProbeReason.CONTACT.value, (ans["detail"], ans["attempts"])
    assert ans["elevation_m"] == pytest.approx(truth, abs=0.01)
    assert run.summary["arm_world_contacts"] == 0
    assert run.summary["exit_code"] == 0
