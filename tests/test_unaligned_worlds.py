"""Worlds whose boxes do not line up with the cells (as no real obstacle does): a free cell can
hold a sliver of a box that no probe line crosses, and the stick meets it along its side. The
run must go on to the end: stop, back out, learn, carry on."""

from __future__ import annotations

import json
from pathlib import Path

from hapex.api import explore

# A wall 2 cm thick whose top (z 0.11) and end (y 0.04) fall inside cells (boundaries x 0.60 +
# 0.06 k, y -0.18 + 0.06 k, z -0.10 + 0.06 k on a 6x6x4 grid), and a post off the cells' lines.
WALL_AND_POST = """
name = "wall-and-post, unaligned"
[[box]]
name = "wall"
min_m = [0.755, -0.40, -0.40]
max_m = [0.775, 0.04, 0.11]
[[box]]
name = "post"
min_m = [0.64, 0.085, -0.40]
max_m = [0.665, 0.11, 0.20]
"""


def test_a_stick_pressed_sideways_after_its_retract_eases_off_across_its_axis(
    tmp_path: Path,
) -> None:
    """A probe from above slid the stick along the wall's top corner (a sliver in a cell held
    free) for 3 s before the force crossed the threshold; the retract and the back-off along
    the probe line kept it on the edge, and the run stopped, exit 4 "force still above
    threshold after retract". Now it eases off the way the force pushes the stick, and the
    run ends. (Transits at full speed beside cells not known free, as before the slow-down
    near them: the path that met the corner.)"""
    from dataclasses import replace

    from hapex.config import load_profile

    world = tmp_path / "wall.toml"
    world.write_text(WALL_AND_POST)
    sim = load_profile("sim")
    full_speed = replace(sim, motion=replace(sim.motion, slow_near_unknown=False))
    run = explore(
        grid=(6, 6, 4),
        world=str(world),
        profile=full_speed,
        fast=True,
        yes=True,
        record=False,
        out=tmp_path / "r",
    )
    s = run.summary
    assert s["exit_code"] == 0 and s["stopped"] is None, s["stopped"]
    assert s["cells"]["unknown"] == 0
    details = json.loads((tmp_path / "r" / "summary.json").read_text())["refusal_details"]
    assert any(d.startswith("eased sideways") for d in details), details
    assert s["arm_world_contacts"] == 0


def test_the_wall_world_with_the_slow_down_near_unknown_space_runs_to_the_end(
    tmp_path: Path,
) -> None:
    """The same world with transits and probes slowed near cells not known free. With transits
    slowed (tenth session) a probe held the cell (1, 1, 2) free with the stick's capsule 0.9 mm
    into the wall (unfelt); the re-tare before the next probe read 1.24 N the weight does not
    explain and stopped the run, exit 4 "sensor_fault: ... is the stick touching something?".
    The stick now eases off such a touch (tests/test_retare.py, the mechanism on its own); with
    probes slowed too (eleventh session) this run's path no longer rests on the wall at a
    re-tare. Either way the run ends, every cell classified, the arm clear of the world."""
    world = tmp_path / "wall.toml"
    world.write_text(WALL_AND_POST)
    run = explore(
        grid=(6, 6, 4), world=str(world), fast=True, yes=True, record=False, out=tmp_path / "r"
    )
    s = run.summary
    assert s["exit_code"] == 0 and s["stopped"] is None, s["stopped"]
    assert s["cells"]["unknown"] == 0
    assert s["arm_world_contacts"] == 0


def test_a_stick_resting_on_a_top_is_not_backed_off_down_into_it() -> None:
    """Box family seed 21 (the probe engineer's trace): a probe passed 0.8 mm into a box's top
    unfelt, a later short move touched it, and the retract ended with the tip still resting on
    the top; the back-off went on along the retract's line, which sloped down, and its steps
    pressed the tip into the top (9 N) until the retract's force limit stopped the run. A
    back-off never steps against the force's push: here it eases the tip up off the top."""
    from types import SimpleNamespace

    import numpy as np

    from hapex.core.world import Box, World
    from tests.probe_helpers import pressed_prober
    from tests.simrig import grid

    shape = (6, 6, 4)
    g = grid(shape)
    target, launch = (2, 1, 2), (2, 2, 2)  # the cell with the box's top, the one above it
    lo = np.asarray(g.center_m(target)) - g.cell_size_m / 2
    top_m = float(lo[2]) + 0.04  # the top 1 cm under the cell's upper face
    world = World("top", (Box((lo[0], lo[1], lo[2] - 0.3), (lo[0] + 0.06, lo[1] + 0.06, top_m)),))
    rig, clock, pr, press = pressed_prober(world, g, shape, launch, target)

    async def body():  # type: ignore[no-untyped-def]
        async with rig:
            out, pressed_at, pressed = await press()
            # The way a retract came, sloping down across the top (its line, reversed).
            way = SimpleNamespace(start_m=pressed_at, target_m=pressed_at + [0.01, 0.0, -0.01])
            leaving = frozenset({target})
            ok = await pr._back_off(way, leaving) or await pr._ease_sideways(leaving)
            return out, pressed, pressed_at, ok, rig.executor.tip_m()

    out, pressed, pressed_at, ok, end = clock.run(body())
    assert out.contact is not None and pressed, "the probe must end pressed on the top"
    assert ok and not rig.monitor.over_threshold
    assert end[2] > pressed_at[2]  # up off the top, never down into it
    assert any("eased" in r for r in pr.result.refusals)
