"""A turn of the tool with its tip held still (hapex.core.pivot_turn)."""

from __future__ import annotations

import numpy as np
from obstacle_family import drawn_world, measure
from simrig import model, profile
from test_directions import direction_pass

from hapex.core.approach import check_joint_path
from hapex.core.oracle import truth_occupied, truth_scene
from hapex.core.pivot_turn import pivot_legs


def test_a_turn_refused_as_one_joint_move_pivots_about_the_tip() -> None:
    """Table family seed 7, with the world known: at (3, 0, 2), between the legs, the turn
    from the stick direction (15, 30) to (-15, 30) as one straight joint move swings the stick
    into the leg in (1, 0, 1); held at the cell's centre, the stick turned in parts, it passes,
    every leg clear, the tip within a millimetre of the centre at every pose."""
    fw = drawn_world("table", 7)
    g, world = fw.grid, fw.world
    prof = profile()
    occupied = truth_occupied(g, world)
    scene = truth_scene(g, prof.body.min_m, prof.body.max_m, model().body_exempt_capsules())
    scene.sync_free(i for i in g.indices() if i not in occupied)
    x = (3, 0, 2)
    a, b = direction_pass(g, (15.0, 30.0)).table, direction_pass(g, (-15.0, 30.0)).table
    q0, q1 = a.reach.q_of(x), b.reach.q_of(x)
    assert q0 is not None and q1 is not None
    straight = check_joint_path(b.model, scene, q0, q1)
    assert not straight.ok and "(1, 0, 1)" in straight.detail
    legs = pivot_legs(b.model, scene, q0, q1, g.center_m(x))
    assert legs is not None and len(legs) >= 2
    np.testing.assert_array_equal(legs[-1], q1)
    q = q0
    centre = np.asarray(g.center_m(x))
    for leg in legs:
        assert check_joint_path(b.model, scene, q, leg).ok
        assert float(np.linalg.norm(b.model.fk_tip(leg)[:3, 3] - centre)) < 1e-3
        q = leg
    # One leg is the straight joint move: refused.
    assert pivot_legs(b.model, scene, q0, q1, g.center_m(x), counts=(1,)) is None


def test_a_launch_reached_only_by_a_pivot_is_probed_from() -> None:
    """Table family seed 7: the cell (3, 1, 2) between the table's back legs is probe-able
    only at (-15, 30), from (3, 0, 2) below it, a launch no path at that direction leads to.
    The tool gets there in at (15, 30) through (3, 0, 0..2) and turned there; as one joint
    move that turn was refused (the stick into a leg), and the entry at (15, 30) needed a turn
    through another direction's pose in front of the grid. Now the run classifies it, every
    cell the learnable oracle lists, nothing against the truth."""
    r = measure(drawn_world("table", 7))
    assert (3, 1, 2) not in r["missed"]
    assert r["missed_learnable"] == []
    assert r["against_truth"] == []
    assert r["arm_contacts"] == 0
