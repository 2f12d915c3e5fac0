"""Without a calibration file the offset is tared at rest, which removes the stick's weight
only at the orientation it was taken at. At each further exploring orientation the rig tares
again at rest (after a check that the change is what the stick's weight can explain)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from simrig import EMPTY, make_rig, model, profile, ready_q, run_on

from hapex.core.control import StopReason
from hapex.core.kinematics import ArmModel
from hapex.runtime.motion import move_joints
from hapex.runtime.passes import use_orientation
from hapex.runtime.retare import retare_if_turned
from hapex.runtime.rig import Rig

FREE_POINT = np.array([0.81, 0.0, 0.20])  # the grid centre (an empty world: free)


# Further exploring orientations (pitch, yaw, roll deg) reachable at FREE_POINT from the ready
# pose: turned right, level and turned further left, tilted further down.
EXTRA_DEG = ((15.0, -30.0, 0.0), (0.0, 45.0, 0.0), (30.0, 30.0, 0.0))


def models_at_extra_orientations() -> list[ArmModel]:
    p = profile()
    return [ArmModel.from_profile(replace(p, tool=p.tool.at_orientation(*o))) for o in EXTRA_DEG]


def mean_lateral_n(rig: Rig, window_s: float = 0.3) -> float:
    t_end = rig.clock.now_s()
    f = np.array(
        [rig.monitor.compensate(s) for s in rig.samples if s.t_s >= t_end - window_s], dtype=float
    )
    m = f.mean(axis=0)
    return float(np.hypot(m[0], m[1]))


async def turn_to(rig: Rig, model: ArmModel) -> None:
    ik = model.ik_tip(FREE_POINT, ready_q())
    assert ik.converged
    out = await move_joints(rig.executor, ik.q)
    assert out.reached
    use_orientation(rig, model)
    await rig.executor.wait_until_still()
    await rig.clock.sleep(0.3)


def test_the_lateral_bias_at_each_exploring_orientation_is_removed() -> None:
    """The review's case: tared at the start pose (the factory home, as on a real arm), the
    50 g stick left 0.70-0.76 N of lateral bias at the exploring orientations."""
    rig, clock = make_rig(EMPTY, None, np.asarray(profile().home_rad))
    found: list[tuple[float, float]] = []

    async def body() -> None:
        for m in [model(), *models_at_extra_orientations()]:
            await turn_to(rig, m)
            before = mean_lateral_n(rig)
            await retare_if_turned(rig)
            await clock.sleep(0.3)  # fresh samples, after any re-tare
            found.append((before, mean_lateral_n(rig)))

    run_on(rig, clock, body)
    assert len(found) == 4
    assert found[0][0] > 0.6, found  # the bias the start's tare left
    assert [r.lateral_bias_before_n > 0.6 for r in rig.tares] == [True], rig.tares
    for _before, after in found:
        assert after < 0.15, found  # removed at every orientation
    assert not rig.latch.tripped


def test_the_explorer_retares_before_its_first_probe_after_the_turn() -> None:
    from test_explorer import explore, tiny_grid

    run = explore(EMPTY, tiny_grid())  # the rig starts at the factory home pose
    assert run.error is None
    tares = run.rig.tares
    assert len(tares) == 1 and tares[0].lateral_bias_before_n > 0.6, tares


def test_no_retare_without_a_turn_that_moves_the_weight_and_none_with_a_calibration() -> None:
    rig, clock = make_rig(EMPTY, None, ready_q())

    async def body() -> None:
        assert await retare_if_turned(rig) is None  # same orientation as at the start's tare
        # Turned 60 degrees about the vertical: the weight reads the same, no re-tare.
        await turn_to(rig, models_at_extra_orientations()[0])
        assert await retare_if_turned(rig) is None

    run_on(rig, clock, body)
    assert rig.tares == []

    rig, clock = make_rig(EMPTY, None, np.asarray(profile().home_rad))

    async def calibrated() -> None:
        rig.tare_R_sensor = None  # as when a calibration file compensates
        rig.tare_offset_n = None
        await turn_to(rig, model())
        assert await retare_if_turned(rig) is None

    run_on(rig, clock, calibrated)
    assert rig.tares == []


def test_a_retare_that_the_sticks_weight_cannot_explain_is_a_sensor_fault() -> None:
    """Touching something (or a confused sensor) at the new orientation: no tare taken."""
    rig, clock = make_rig(EMPTY, None, np.asarray(profile().home_rad))
    assert rig.sim is not None

    async def body() -> None:
        await turn_to(rig, model())
        compensate = rig.monitor.compensate
        rig.sim.sensor.inject_false_offset((3.0, 0.0, 0.0))  # type: ignore[union-attr]
        await rig.clock.sleep(0.3)
        assert await retare_if_turned(rig) is None
        assert rig.monitor.compensate is compensate

    run_on(rig, clock, body)
    ev = rig.latch.event
    assert ev is not None and ev.reason is StopReason.SENSOR_FAULT
    assert "re-tare after a" in ev.detail and "touching something" in ev.detail
    assert rig.tares == []


def test_a_retare_finding_the_stick_resting_lightly_on_something_eases_off_it() -> None:
    """A probe can hold a cell free with the stick's side a millimetre inside a sliver (under
    the thresholds: unfelt); the re-tare at the next orientation then reads what the weight does
    not explain (unaligned wall world: 1.24 N, and the run stopped, "is the stick touching
    something?"). With an explorer's way off, the stick eases off the way the reading pushes
    it, in checked steps, and the tare is taken where the reading is explained."""
    from simrig import grid, true_tip

    from hapex.core.grid import CellState
    from hapex.core.map import ExplorationMap
    from hapex.core.planners import make_planner
    from hapex.core.reach import compute_reach
    from hapex.core.world import Box, World
    from hapex.runtime.explorer import Explorer

    g = grid((10, 10, 6))
    reach = compute_reach(model(), g, ready_q())

    def rig_and_explorer(world: World):  # type: ignore[no-untyped-def]
        rig, clock = make_rig(world, g, np.asarray(profile().home_rad))
        cells = ExplorationMap(g)
        for c in g.indices():
            cells.classify(c, CellState.FREE)
        return rig, clock, Explorer(rig, g, make_planner("sweep", g, 0), reach, cells=cells)

    async def rest_tip(rig, ex):  # type: ignore[no-untyped-def]
        ex._apply_resumed_scene()
        await turn_to(rig, model())
        return true_tip(rig)

    # Where the stick's tip truly comes to rest at FREE_POINT (the arm's sag and its encoder
    # counts: under a millimetre off), in an empty world.
    rig, clock, ex = rig_and_explorer(World("empty", ()))
    p = run_on(rig, clock, lambda: rest_tip(rig, ex))
    # A small block beside it, 0.9 mm into the tip's sphere (about 1.8 N, under the 2 N lateral
    # threshold).
    r = profile().tool.stick_radius_m
    lo = (p[0] - 0.004, p[1] + r - 0.0009, p[2] - 0.004)
    rig, clock, ex = rig_and_explorer(
        World("graze", (Box(lo, (p[0] + 0.004, p[1] + 0.02, p[2] + 0.004)),))
    )

    async def body():  # type: ignore[no-untyped-def]
        pressed = await rest_tip(rig, ex)
        rec = await retare_if_turned(rig, ex.ease_off_rest)
        return pressed, rec, true_tip(rig)

    pressed, rec, end = run_on(rig, clock, body)
    assert rig.latch.event is None, rig.latch.event
    assert rec is not None and rec.eased
    assert any("off a light touch found at rest" in d for d in ex.result.refusals)
    moved = end - pressed
    assert 0.0 < float(np.linalg.norm(moved)) <= 0.006 and moved[1] < 0.0  # off the block, -y
