"""Issue 10 item 4, "blocked means nothing could be done with all that is known at the end":
what counts as a possible probe (the launch's pose as well as its line), for the runtime and
the oracles alike."""

from __future__ import annotations

import numpy as np
import pytest
from obstacle_family import drawn_world, measure
from simrig import model, profile
from test_directions import direction_pass
from test_obstacle_worlds import world_rule

from hapex.core.oracle import truth_occupied, truth_scene
from hapex.core.probe_options import find_probe, pose_clear
from hapex.runtime.explorer.entry import EntryMixin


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


def test_an_entry_turns_the_tool_even_with_the_tip_already_in_front(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Wall-gap family seed 9: a turned group enters at (1, 1, 0) with the tip already at the
    point in front of it (the last group left the grid there), the stick still at the last
    group's direction (its axis 0.87 off, as a norm of the axis difference). Taken for there
    already, the entry began its line with the stick at the old direction (its check refused
    it: the joints jump 39 degrees at the first step). The way to the front ends with the tip
    there and the stick at the group's direction, every time it says it got there."""
    seen: list[tuple[float, float, bool]] = []
    orig = EntryMixin._go_to_front

    def axis_off(ex: EntryMixin) -> float:
        q = ex.rig.executor.measured_q()
        return float(
            np.linalg.norm(ex.rig.model.fk_tip(q)[:3, 2] - ex.rig.model.exploring_rotation()[:, 2])
        )

    async def recorded(self: EntryMixin, cell):  # type: ignore[no-untyped-def]
        tip = float(np.linalg.norm(self.rig.executor.tip_m() - self.front_point(cell)))
        off_before = axis_off(self)
        ok = await orig(self, cell)
        tip_after = float(np.linalg.norm(self.rig.executor.tip_m() - self.front_point(cell)))
        seen.append((off_before if tip < 0.002 else 0.0, axis_off(self), ok))
        if ok:
            assert tip_after < 0.003 and axis_off(self) < 0.035, (cell, tip_after, seen[-1])
        return ok

    monkeypatch.setattr(EntryMixin, "_go_to_front", recorded)
    r = measure(drawn_world("wall-gap", 9))
    # The case arose: the tip in front, the stick at another direction.
    assert any(before > 0.5 and ok for before, _after, ok in seen)
    assert r["against_truth"] == []
    assert r["arm_contacts"] == 0
