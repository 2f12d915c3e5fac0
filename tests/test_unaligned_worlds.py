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
    run ends."""
    world = tmp_path / "wall.toml"
    world.write_text(WALL_AND_POST)
    run = explore(
        grid=(6, 6, 4), world=str(world), fast=True, yes=True, record=False, out=tmp_path / "r"
    )
    s = run.summary
    assert s["exit_code"] == 0 and s["stopped"] is None, s["stopped"]
    assert s["cells"]["unknown"] == 0
    details = json.loads((tmp_path / "r" / "summary.json").read_text())["refusal_details"]
    assert any(d.startswith("eased sideways") for d in details), details
    assert s["arm_world_contacts"] == 0
