"""The scene's memo of whole answers (hapex/core/answer_memo.py) and the collector's freeze
after each move (hapex/runtime/motion/collector.py): performance only, so every answer served
must be the one the computation gives for the scene as it is now (issue 9, seventh session).
Pure geometry on the 10x10x6 grid of profile ``sim`` for the memo; the simulated rig for the
collector. About a second."""

from __future__ import annotations

import gc
from dataclasses import replace
from functools import lru_cache
from types import SimpleNamespace

import numpy as np
from simrig import grid, make_rig, profile, ready_q, run_on
from simrig import model as model_of_rig

from hapex.core import approach
from hapex.core.approach import LineCheck, check_joint_path, check_line
from hapex.core.collision import CollisionScene
from hapex.core.grid import Index
from hapex.core.kinematics import ArmModel
from hapex.core.passable import passable_cells
from hapex.runtime.motion import MoveKind

G = grid((10, 10, 6))
# The straight-forward direction at row h = 3 (tests/test_plan_clearance.py): the line from
# (6, 3, 4) to (6, 3, 5) passes, but for the tool sensor's planning clearance to (5, 2, 1).
FORWARD_SEED = [3.044, 4.382, 0.994, 2.21, 2.287, 3.856]
BLOCKER: Index = (5, 2, 1)


@lru_cache(maxsize=1)
def model() -> ArmModel:
    """The arm with the stick straight forward (pitch and yaw 0)."""
    prof = profile()
    return ArmModel.from_profile(replace(prof, tool=prof.tool.at_orientation(0.0, 0.0, 0.0)))


def _at(cell: Index) -> np.ndarray:
    ik = model().ik_tip(np.asarray(G.center_m(cell)), np.asarray(FORWARD_SEED))
    assert ik.converged
    return np.asarray(ik.q)


def _scene(not_free: set[Index]) -> CollisionScene:
    lo, hi = model().body_box()
    scene = CollisionScene(G, lo, hi, body_exempt=model().body_exempt_capsules())
    scene.sync_free(set(G.indices()) - not_free)
    return scene


def _same(a: LineCheck, b: LineCheck) -> bool:
    ends = (a.q_end is None and b.q_end is None) or (
        a.q_end is not None and b.q_end is not None and a.q_end.tobytes() == b.q_end.tobytes()
    )
    return ends and (a.ok, a.reason, a.detail, a.fraction, a.blocking) == (
        b.ok, b.reason, b.detail, b.fraction, b.blocking
    )  # fmt: skip


def _plain(scene: CollisionScene, q: np.ndarray, to: np.ndarray, **kw: float) -> LineCheck:
    """The line's answer computed, without the memo."""
    args = {"step_m": 0.005, "max_joint_step_rad": 0.15, "sigma_min": 0.02}
    args["clearance_m"] = approach.PLAN_CLEARANCE_M
    args.update(kw)
    return approach._check_line(model(), scene, q, to, (), **args)


def test_a_line_asked_again_gets_the_computed_answer_until_the_scene_changes() -> None:
    m = model()
    q = _at((6, 3, 4))
    to = np.asarray(G.center_m((6, 3, 5)))
    scene = _scene({BLOCKER, (0, 0, 0)})
    refused = check_line(m, scene, q, to)
    assert not refused.ok and f"cell {BLOCKER}" in refused.detail
    again = check_line(m, scene, q.copy(), to.copy())
    assert scene.answers.served == 1  # the second question was not computed again
    assert _same(again, refused) and _same(again, _plain(scene, q, to))
    # Other arguments are other questions.
    passed = check_line(m, scene, q, to, clearance_m=0.0)
    assert passed.ok and scene.answers.served == 1
    assert _same(passed, _plain(scene, q, to, clearance_m=0.0))
    # A served answer's joints are a copy: changing them changes no later answer.
    served = check_line(m, scene, q, to, clearance_m=0.0)
    assert scene.answers.served == 2 and served.q_end is not passed.q_end
    assert served.q_end is not None
    served.q_end[:] = 0.0
    assert _same(check_line(m, scene, q, to, clearance_m=0.0), passed)
    assert scene.answers.served == 3
    # A cell made free: the passing line stands (served), the collision's refusal is computed
    # again (the freed cell could have been its hit), and both are what the computation gives.
    scene.set_free((0, 0, 0))
    assert _same(check_line(m, scene, q, to, clearance_m=0.0), passed)
    assert scene.answers.served == 4
    assert _same(check_line(m, scene, q, to), refused)
    assert scene.answers.served == 4
    # The blocking cell made free: the line passes now, as computed.
    scene.set_free(BLOCKER)
    now = check_line(m, scene, q, to)
    assert now.ok and _same(now, _plain(scene, q, to)) and scene.answers.served == 4
    # A cell an obstacle again: nothing stands; refused again, as computed.
    scene.set_obstacle(BLOCKER)
    assert len(scene.answers) == 0
    assert _same(check_line(m, scene, q, to), refused) and scene.answers.served == 4
    # A refusal for reach stands as cells are freed: the same answer, from the memo.
    beyond = to + np.array([-0.3, 0.0, 0.3])
    far = check_line(m, scene, q, beyond, clearance_m=0.0)
    assert far.reason is approach.Refusal.OUT_OF_REACH
    scene.set_free(BLOCKER)
    assert _same(check_line(m, scene, q, beyond, clearance_m=0.0), far)
    assert scene.answers.served == 5
    assert _same(far, _plain(scene, q, beyond, clearance_m=0.0))


def test_a_joint_path_asked_again_gets_the_computed_answer() -> None:
    m = model()
    here, there, side = _at((6, 3, 4)), _at((6, 3, 5)), _at((6, 4, 4))
    scene = _scene({(6, 3, 5), BLOCKER})

    def plain(a: np.ndarray, b: np.ndarray) -> LineCheck:
        return approach._check_joint_path(m, scene, a, b, 0.02, approach.PLAN_CLEARANCE_M)

    into = check_joint_path(m, scene, here, there)  # the stick ends in a cell not known free
    assert not into.ok and "cell (6, 3, 5)" in into.detail
    aside = check_joint_path(m, scene, here, side)
    assert aside.ok
    assert _same(check_joint_path(m, scene, here, there), into)
    assert _same(check_joint_path(m, scene, here, side), aside)
    assert scene.answers.served == 2
    # A cell made free: the clear path stands (served), the refusal is computed again.
    scene.set_free(BLOCKER)
    assert _same(check_joint_path(m, scene, here, side), aside) and scene.answers.served == 3
    assert _same(check_joint_path(m, scene, here, there), into) and scene.answers.served == 3
    scene.set_free((6, 3, 5))
    now = check_joint_path(m, scene, here, there)
    assert now.ok and _same(now, plain(here, there)) and _same(aside, plain(here, side))


def test_passable_cells_from_the_memo_are_those_a_fresh_scene_computes() -> None:
    m = model()
    cells = [(i, 3, 5) for i in range(3, 8)] + [(6, 3, 4), (6, 4, 4), (6, 2, 4)]
    poses = {c: _at(c) for c in cells}
    reach = SimpleNamespace(q_of=poses.get, is_in_reach=lambda c: c in poses)
    not_free = {(5, 2, 2), (5, 2, 3), (6, 2, 3), BLOCKER}
    scene = _scene(not_free)
    first = passable_cells(cells, reach, m, scene)  # type: ignore[arg-type]
    served = scene.answers.served
    assert passable_cells(cells, reach, m, scene) == first  # type: ignore[arg-type]
    assert scene.answers.served == served + len(cells)
    assert first == passable_cells(cells, reach, m, _scene(not_free))  # type: ignore[arg-type]
    # Cells under the poses made obstacles: answers as a fresh scene with them gives.
    for extra in ((6, 3, 4), (6, 4, 4), (5, 3, 5)):
        not_free.add(extra)
        scene.set_obstacle(extra)
        got = passable_cells(cells, reach, m, scene)  # type: ignore[arg-type]
        assert got == passable_cells(cells, reach, m, _scene(not_free))  # type: ignore[arg-type]
        assert got != first
    assert not passable_cells(cells, reach, m, _scene(set(G.indices())))  # type: ignore[arg-type]
    # Cells made free again: the clear poses' answers stand (served), the others are computed.
    for freed in ((5, 3, 5), (6, 4, 4), (6, 3, 4)):
        not_free.discard(freed)
        scene.set_free(freed)
        before = scene.answers.served
        got = passable_cells(cells, reach, m, scene)  # type: ignore[arg-type]
        assert got == passable_cells(cells, reach, m, _scene(not_free))  # type: ignore[arg-type]
        assert before < scene.answers.served < before + len(cells)
    assert got == first


def test_what_a_move_leaves_alive_is_frozen_until_the_rig_stops() -> None:
    rig, clock = make_rig(q0=ready_q())
    start = np.asarray(model_of_rig().fk_tip(ready_q())[:3, 3])
    frozen: list[int] = []

    async def body() -> None:
        frozen.append(gc.get_freeze_count())
        out = await rig.executor.move_line(start + np.array([0.0, 0.03, 0.0]), 0.05, MoveKind.JOG)
        assert out.reached, out.stop
        frozen.append(gc.get_freeze_count())

    gc.unfreeze()
    run_on(rig, clock, body)
    # The move's survivors (among them its force samples) left the collector's generations.
    assert len(rig.samples) > 100
    assert frozen[1] >= frozen[0] + len(rig.samples)
    assert gc.get_freeze_count() == 0  # the rig's stop returned them
