"""The dense upper bound's own checks (hapex/core/oracle_dense.py): the arm's length, which ends
a (direction, launch) pair before any IK, and the IK stage's closest approach."""

from __future__ import annotations

import numpy as np
from simrig import model, profile, ready_q

from hapex.core.collision import CollisionScene
from hapex.core.directions import Direction
from hapex.core.grid import GridSpec
from hapex.core.oracle_dense import (
    DenseSettings,
    Stage,
    _AtRotation,
    _pair,
    _tool_capsules,
    arm_length,
    dense_verdicts,
)
from hapex.core.probe_options import ProbeRule


def test_the_arm_length_bounds_joint_6_at_any_joints() -> None:
    """At random joint angles within the limits, joint 6's origin is on the stick's axis the
    bound's distance behind the tip and no farther from the shoulder than the bound."""
    m = model()
    bound = arm_length(m)
    assert bound is not None
    lo = np.where(np.isinf(m.lower_rad), -np.pi, m.lower_rad)
    hi = np.where(np.isinf(m.upper_rad), np.pi, m.upper_rad)
    rng = np.random.default_rng(3)
    farthest = 0.0
    for _ in range(400):
        q = rng.uniform(lo, hi)
        T = m.fk_tip(q)
        j6 = m.joint_origins_m(q)[5]
        assert np.allclose(T[:3, 3] - bound.behind_tip_m * T[:3, 2], j6, atol=1e-9)
        d = bound.wrist_distance_m(T[:3, 3], T[:3, 2])
        assert d <= bound.radius_m + 1e-9
        farthest = max(farthest, d)
    assert farthest > 0.9 * bound.radius_m  # the bound is not loose by more than 10 %


def test_a_cell_beyond_the_arm_ends_at_the_arm_length_with_no_ik() -> None:
    """1.35 m ahead the tip is farther than joint 6's reach plus the tool at every direction:
    every pair whose tool fits ends at the arm's length, and the reason names the distances.
    With the bound off the same pairs go to IK, which fails at every one."""
    g = GridSpec.placed((2, 2, 2), 0.06, 1.35, -0.04)
    prof = profile()
    args = (model(), g, frozenset(), frozenset(g.indices()), [(0, 0, 1)], ProbeRule(40.0, 10.0))
    body = (prof.body.min_m, prof.body.max_m, [ready_q()])
    (v,) = dense_verdicts(*args, *body)
    assert v.stage is Stage.ARM_LENGTH and v.how is None
    assert set(v.pairs) <= {Stage.RULE, Stage.TOOL, Stage.ARM_LENGTH}
    assert v.pairs[Stage.ARM_LENGTH] > 100
    assert "from the shoulder" in v.detail
    off = DenseSettings(step_deg=30.0, use_arm_length=False)
    (w,) = dense_verdicts(*args, *body, settings=off)
    assert w.stage in (Stage.NO_IK, Stage.JOINT_LIMITS)
    assert Stage.ARM_LENGTH not in w.pairs


def test_the_ik_stage_reports_the_closest_seed_whatever_their_order() -> None:
    """Past the arm's reach at that direction, two seeds end at different distances from the
    launch; the pair's detail and gap are the closer one's in either order."""
    g = GridSpec.placed((1, 1, 2), 0.06, 0.92, -0.03)
    m, prof = model(), profile()
    scene = CollisionScene(g, prof.body.min_m, prof.body.max_m, stick_parts=("stick",))
    scene.sync_free(g.indices())
    R = Direction(-30.0, 30.0).rotation()
    at = _AtRotation(m, R)
    rng = np.random.default_rng(0)
    r = [rng.uniform(-3, 3, 6) for _ in range(3)]
    t, n = (0, 0, 1), (0, 0, 0)
    p_n, c = np.asarray(g.center_m(n)), np.asarray(g.center_m(t))
    tool = _tool_capsules(m, ready_q())
    rule = ProbeRule(40.0, 10.0)
    a = _pair(at, scene, t, n, p_n, c, R[:, 2], rule, tool, [r[0], r[2]], None, [], None)
    b = _pair(at, scene, t, n, p_n, c, R[:, 2], rule, tool, [r[2], r[0]], None, [], None)
    assert a[0] is b[0] is Stage.JOINT_LIMITS
    assert a[1] == b[1] == "closest 11 mm off"
    assert a[3] == b[3] and 0.010 < a[3] < 0.011
