"""Checks before a move keep a clearance on every part but the stick and start where the move
was planned from; the stick's sub-millimetre class is settled (issue 10, fifth and sixth
sessions): the benchmark run's two failures of this class, rebuilt from their recorded
joints on the 10x10x6 grid of profile ``sim`` with one or two cells not known free. Pure
geometry (IK, capsules, the collision scene): no rig, no clock; well under a second each."""

from __future__ import annotations

import asyncio
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
from simrig import profile

from hapex.core.approach import (
    PLAN_CLEARANCE_M,
    check_line,
    planned_capsules,
    planned_start,
)
from hapex.core.collision import CollisionScene
from hapex.core.grid import GridSpec, Index
from hapex.core.kinematics import ArmModel
from hapex.runtime.explorer.bookkeeping import ExplorerCore
from hapex.runtime.motion import MoveKind


def _setup(pitch_deg: float, yaw_deg: float, not_free: list[Index]):  # type: ignore[no-untyped-def]
    prof = profile()
    m = ArmModel.from_profile(replace(prof, tool=prof.tool.at_orientation(pitch_deg, yaw_deg, 0.0)))
    grid = prof.grid.spec((10, 10, 6))
    lo, hi = m.body_box()
    scene = CollisionScene(grid, lo, hi, body_exempt=m.body_exempt_capsules())
    scene.sync_free(set(grid.indices()) - set(not_free))
    return m, grid, scene


def _at(m: ArmModel, grid: GridSpec, cell: Index, seed: list[float]) -> np.ndarray:
    ik = m.ik_tip(np.asarray(grid.center_m(cell)), np.asarray(seed))
    assert ik.converged
    return np.asarray(ik.q)


def _starts_within(m: ArmModel, q: np.ndarray, n: int, seed: int) -> list[np.ndarray]:
    """Configurations like those a move ends in: the tip within 1 mm of ``q``'s, the stick's
    axis a few hundredths of a degree off (joint noise of ~1e-4 rad)."""
    rng = np.random.default_rng(seed)
    tip = m.fk_tip(q)[:3, 3]
    out = []
    while len(out) < n:
        qq = q + rng.normal(scale=1.5e-4, size=6)
        if float(np.linalg.norm(m.fk_tip(qq)[:3, 3] - tip)) <= 0.001:
            out.append(qq)
    return out


# The straight-forward direction at the tip height of row h = 3: the tool sensor's capsule is
# tangent to the top of row 2 (the benchmark's floor object). Recorded joints of the run that
# ended with the sensor 0.5 mm inside that margin (BENCHMARKS 3a, fourth session).
FORWARD_SEED = [3.044, 4.382, 0.994, 2.21, 2.287, 3.856]


def test_a_move_whose_sensor_would_end_tangent_to_a_cell_not_known_free_is_refused() -> None:
    m, grid, scene = _setup(0.0, 0.0, [(5, 2, 1)])
    q_from = _at(m, grid, (6, 3, 4), FORWARD_SEED)
    to = np.asarray(grid.center_m((6, 3, 5)))
    # No clearance: the line passes with the sensor touching (5, 2, 1)'s box at its end.
    assert check_line(m, scene, q_from, to, clearance_m=0.0).ok
    chk = check_line(m, scene, q_from, to)
    assert not chk.ok and "tool_sensor with cell (5, 2, 1)" in chk.detail
    # An end 0.3 mm lower (within the end tolerance) puts the sensor's capsule in that cell:
    # the control loop's own check (no clearance) sees it there.
    q_end = _at(m, grid, (6, 3, 5), FORWARD_SEED)
    low = m.ik_tip(to - np.array([0.0, 0.0, 0.0003]), q_end)
    assert low.converged
    assert scene.check_open(m.collision_capsules(low.q), ()).collides
    assert not scene.check_open(planned_capsules(m, q_end, 0.0), ()).collides


# From above, tilted (50 down, 30 left), probing (7, 6, 3) sideways from (8, 6, 3): the stick's
# body passes (7, 6, 2) (occupied) with 0.65 mm to spare. Recorded joints of the --fast run in
# which the probe was refused by where the transit to (8, 6, 3) had ended (at rest, 0.97 mm off
# the centre), and of a step 40 ms before it (0.6 mm off), from which it was allowed.
ABOVE_SEED = [2.994163, 3.687863, 2.614611, 5.527616, 1.692157, 7.673225]
AT_REST = [2.994357, 3.690383, 2.618947, 5.526426, 1.695143, 1.388776]
BEFORE = [2.994404, 3.690335, 2.619553, 5.526335, 1.695318, 1.388842]


class _Executor:
    """The executor as the explorer's checks see it: the measured joints, and a fine settle
    (a jog) that ends on the lattice point it is sent to."""

    def __init__(self, m: ArmModel, q: np.ndarray, settle_to: np.ndarray | None) -> None:
        self.m, self.q, self.settle_to, self.jogs = m, q, settle_to, []

    def measured_q(self) -> np.ndarray:
        return self.q


def _explorer(m: ArmModel, grid: GridSpec, scene: CollisionScene, ex: _Executor):  # type: ignore[no-untyped-def]
    """An explorer core over the rig's model, scene and executor, no rig running."""
    core = ExplorerCore.__new__(ExplorerCore)
    core.rig = SimpleNamespace(model=m, scene=scene, executor=ex, latch=None)  # type: ignore[assignment]
    core.grid = grid
    core.probe_speed_mps = 0.1
    core.status = SimpleNamespace(phase="")  # type: ignore[assignment]
    core.result = SimpleNamespace(settles=0)  # type: ignore[assignment]

    async def line(target_m, speed, kind, open_cells=frozenset(), **kw):  # type: ignore[no-untyped-def]
        ex.jogs.append((np.asarray(target_m), kind))
        if ex.settle_to is not None:
            ex.q = ex.settle_to
        return SimpleNamespace(reached=ex.settle_to is not None)

    core._line = line  # type: ignore[method-assign]
    core._check_abort = lambda out=None: None  # type: ignore[method-assign]
    return core


def test_a_probe_refused_or_allowed_alike_wherever_within_a_millimetre_the_arm_rests() -> None:
    m, grid, scene = _setup(50.0, 30.0, [(7, 6, 2), (7, 6, 3)])
    target = np.asarray(grid.center_m((7, 6, 3)))
    open_cells = frozenset({(7, 6, 3)})
    rest, before = np.asarray(AT_REST), np.asarray(BEFORE)
    # Checked from where the arm happens to be (the stick keeps no clearance): two answers a
    # millimetre apart.
    assert not check_line(m, scene, rest, target, open_cells, clearance_m=0.0).ok
    assert check_line(m, scene, before, target, open_cells, clearance_m=0.0).ok
    # As planned (from the grid point the transit was sent to, the planning clearance on
    # every part but the stick): one answer for these two and for other ends within a
    # millimetre, the nominal pose's: allowed (the stick clears (7, 6, 2) by 0.65 mm).
    q_nom = _at(m, grid, (8, 6, 3), ABOVE_SEED)
    starts = [rest, before, *_starts_within(m, q_nom, 8, seed=3)]
    planned = {
        check_line(m, scene, planned_start(m, grid, q), target, open_cells).ok for q in starts
    }
    assert planned == {check_line(m, scene, q_nom, target, open_cells).ok} == {True}
    # The explorer's probe check: from the rest 0.97 mm off the line is refused along the
    # path the arm would take, so the arm settles on the planned start first (one jog to the
    # lattice point) and the probe is allowed from there, as it is without a settle from the
    # pose 0.6 mm off.
    ex = _Executor(m, rest, settle_to=q_nom)
    core = _explorer(m, grid, scene, ex)
    assert not core._precheck(target, open_cells).ok
    chk = asyncio.run(core._settled_precheck(target, open_cells))
    assert chk.ok and len(ex.jogs) == 1 and core.result.settles == 1
    point, kind = ex.jogs[0]
    assert kind is MoveKind.JOG
    np.testing.assert_allclose(point, grid.center_m((8, 6, 3)), atol=1e-5)
    ex2 = _Executor(m, before, settle_to=q_nom)
    assert asyncio.run(_explorer(m, grid, scene, ex2)._settled_precheck(target, open_cells)).ok
    assert ex2.jogs == []
    # A settle that does not end where it was sent refuses the probe (no move from a pose
    # the line was refused from).
    ex3 = _Executor(m, rest, settle_to=None)
    assert not asyncio.run(_explorer(m, grid, scene, ex3)._settled_precheck(target, open_cells)).ok


def test_a_line_refused_as_planned_is_refused_wherever_the_arm_rests() -> None:
    # The sensor tangent to the floor object's top at the end of the forward line: refused
    # as planned (the sensor keeps the clearance), with no settle, from every end near the
    # planned start, including those from which the raw line would pass.
    m, grid, scene = _setup(0.0, 0.0, [(5, 2, 1)])
    q_from = _at(m, grid, (6, 3, 4), FORWARD_SEED)
    to = np.asarray(grid.center_m((6, 3, 5)))
    for q in [q_from, *_starts_within(m, q_from, 4, seed=5)]:
        ex = _Executor(m, q, settle_to=q_from)
        chk = asyncio.run(_explorer(m, grid, scene, ex)._settled_precheck(to, frozenset()))
        assert not chk.ok and "tool_sensor with cell (5, 2, 1)" in chk.detail
        assert ex.jogs == []


def test_planned_start_snaps_to_the_lattice_point_only_within_the_tolerance() -> None:
    m, grid, _scene = _setup(50.0, 30.0, [])
    q_nom = _at(m, grid, (8, 6, 3), ABOVE_SEED)
    for q in _starts_within(m, q_nom, 3, seed=1):
        p = m.fk_tip(planned_start(m, grid, q))[:3, 3]
        np.testing.assert_allclose(p, grid.center_m((8, 6, 3)), atol=1e-5)
    # The point in front of a nearest-layer cell is on the lattice too (outside the grid).
    front = np.asarray(grid.center_m((8, 6, 0))) - np.array([grid.cell_size_m, 0.0, 0.0])
    ik = m.ik_tip(front + np.array([0.0, 0.0007, 0.0]), q_nom)
    assert ik.converged
    p = m.fk_tip(planned_start(m, grid, ik.q))[:3, 3]
    np.testing.assert_allclose(p, front, atol=1e-5)
    # 5 mm off every lattice point: left where it is.
    far = m.ik_tip(np.asarray(grid.center_m((8, 6, 3))) + np.array([0.0, 0.0, 0.005]), q_nom)
    assert far.converged
    np.testing.assert_array_equal(planned_start(m, grid, far.q), far.q)


def test_the_clearances() -> None:
    m, _grid, _scene = _setup(50.0, 30.0, [])
    q = np.asarray(ABOVE_SEED)
    raw = {c.name: c.radius_m for c in m.collision_capsules(q)}
    planned = planned_capsules(m, q)
    assert {c.name for c in planned} == set(raw)
    for c in planned:
        if c.part.value == "stick":
            assert c.radius_m == raw[c.name]
        else:
            assert c.radius_m == raw[c.name] + PLAN_CLEARANCE_M
    assert [c.radius_m for c in planned_capsules(m, q, 0.0)] == list(raw.values())
