"""Issue 10 item 4, "blocked means nothing could be done with all that is known at the end":
what counts as a possible probe (the launch's pose as well as its line), for the runtime and
the oracles alike."""

from __future__ import annotations

import numpy as np
from obstacle_family import drawn_world, measure
from simrig import model, profile
from test_directions import direction_pass
from test_obstacle_worlds import world_rule

from hapex.core.oracle import truth_occupied, truth_scene
from hapex.core.probe_options import find_probe, pose_clear


def test_a_launch_whose_pose_collides_is_no_probe() -> None:
    """Wall-gap family seed 6: at the stick direction (-15, -30) the reach-table pose at the
    free cell (1, 1, 2) lays the stick into the wall's cell (2, 0, 1), while the probe line from
    it into (1, 2, 2) clears the wall from its first step on (:func:`check_line` checks the
    steps, not the start). No arm can be there: with full knowledge of the world that is no
    probe of (1, 2, 2) (both oracles counted it, the run could never make it)."""
    fw = drawn_world("wall-gap", 6)
    g, world = fw.grid, fw.world
    table = direction_pass(g, (-15.0, -30.0)).table
    prof = profile()
    occupied = truth_occupied(g, world)
    scene = truth_scene(g, prof.body.min_m, prof.body.max_m, model().body_exempt_capsules())
    free = [i for i in g.indices() if i not in occupied]
    scene.sync_free(free)
    launch, target = (1, 1, 2), (1, 2, 2)
    assert launch in free and (2, 0, 1) in occupied
    q = np.asarray(table.reach.q_of(launch), dtype=float)
    assert not pose_clear(scene, table.model, q)
    got = find_probe(table, scene, g, free, target, world_rule())
    assert got != launch
    # Every neighbour launch find_probe gives anywhere in this world has a clear pose.
    for t in g.indices():
        if t in occupied:
            continue
        got = find_probe(table, scene, g, free, t, world_rule())
        if isinstance(got, tuple) and got[1] < g.shape[1]:
            q_l = np.asarray(table.reach.q_of(got), dtype=float)
            assert pose_clear(scene, table.model, q_l), (t, got)


def test_probes_still_possible_at_the_end_are_made() -> None:
    """Pillars family seed 6 (two pillars side by side at the near face's left end): the
    groups left the three near-face cells beside them, (0, 0..2, 0), unknown: the probe from the
    point in front of each was found possible but made from inside the grid, where the way out
    to the front was refused. The last check before the last word (hapex.runtime.final_check)
    takes the tip out of the grid first and makes it: every cell the learnable oracle lists is
    classified, nothing against the truth."""
    r = measure(drawn_world("pillars", 6))
    assert not {(0, 0, 0), (0, 1, 0), (0, 2, 0)} & set(r["missed"])
    assert r["missed_learnable"] == []
    assert r["against_truth"] == []
    assert r["arm_contacts"] == 0
