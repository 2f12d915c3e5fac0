"""The oracles count a probe only from a launch the tool can get to (hapex.core.launch_reach):
a launch cell at a direction that no entry, line or turn of the tool reaches is no probe."""

from __future__ import annotations

import numpy as np
from obstacle_family import drawn_world
from simrig import model, profile
from test_directions import direction_pass, direction_pass_or_none
from test_obstacle_worlds import profile_directions, world_rule

from hapex.core.approach import check_joint_path, check_line
from hapex.core.launch_reach import LaunchReach
from hapex.core.oracle import learnable, oracle, reachable_free, truth_occupied, truth_scene
from hapex.core.pivot_turn import pivot_legs


def test_a_launch_no_move_of_the_tool_gets_to_is_no_probe() -> None:
    """Pillars family seed 11: the probe of (4, 1, 3) at (35, 60) from (4, 2, 3) (the far
    corner, behind the pillar in (4, 0..2, 2)) has a clear pose and a clear line, and both
    oracles counted it. With the world known, the tool gets to (4, 2, 3) at (50, +-30) only,
    and the turn from there to (35, 60) sweeps the stick through the pillar's cell, straight or
    pivoting about the tip; its one free neighbour's pose at (35, 60) collides. No run can make
    that probe: neither oracle counts (4, 1, 3), every other cell stays."""
    fw = drawn_world("pillars", 11)
    g, world, rule = fw.grid, fw.world, world_rule()
    dirs = [d for d in profile_directions() if direction_pass_or_none(g, d) is not None]
    tables = [direction_pass(g, d).table for d in dirs]
    prof = profile()
    body = (prof.body.min_m, prof.body.max_m, model().body_exempt_capsules())
    occupied = truth_occupied(g, world)
    scene = truth_scene(g, *body)
    scene.sync_free(i for i in g.indices() if i not in occupied)
    k = dirs.index((35.0, 60.0))
    launch, target = (4, 2, 3), (4, 1, 3)
    reach = LaunchReach(tables, scene, g, reachable_free(g, occupied), rule)
    q = reach.q((launch, k))
    assert q is not None  # the pose is clear,
    center = np.asarray(g.center_m(target), dtype=float)
    assert check_line(tables[k].model, scene, q, center, frozenset({target})).ok  # the line too
    assert not reach.reachable(k, launch)
    # The directions the tool gets to the launch at turn to (35, 60) through the pillar.
    got = [j for j in range(len(dirs)) if (launch, j) in reach.lined()]
    assert got
    for j in got:
        q_j = reach.q((launch, j))
        assert q_j is not None
        assert not check_joint_path(tables[k].model, scene, q_j, q).ok
        p = np.asarray(g.center_m(launch), dtype=float)
        assert pivot_legs(tables[k].model, scene, q_j, q, p) is None
    full = oracle(g, world, tables, rule, *body)
    learn = learnable(g, world, tables, rule, *body, through=prof.grid.through_probes)
    assert target not in full.probeable
    assert target not in learn.probeable
    assert len(full.probeable) == 56 and len(learn.probeable) == 56  # 57 before, all but it
