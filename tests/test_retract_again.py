"""A retract refused on the way back tries the other safe ways out before the run stops
(hapex.runtime.retract_again): the line again from where it stopped, then the joint path back
to where the move started."""

from __future__ import annotations

import pytest
from obstacle_family import drawn_world, measure

import hapex.runtime.retract_again as retract_again


def _refusals_of_the_way_back(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """What each retract refused on the way did, as its refusal line says."""
    said: list[str] = []
    orig = retract_again.retract_again

    async def recorded(ex, out, to_m, leaving):  # type: ignore[no-untyped-def]
        n = len(ex.result.refusals)
        back = await orig(ex, out, to_m, leaving)
        said.extend(ex.result.refusals[n:] or ["not got back"])
        return back

    monkeypatch.setattr(retract_again, "retract_again", recorded)
    return said


def test_a_retract_refused_on_the_way_goes_on_from_where_it_stopped(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Table family seed 6: the probe of (1, 2, 2) from (2, 2, 2) met the table's top; the
    stick had passed within a millimetre of occupied (1, 2, 1) on the way in, and 1 cm back on
    the way out (0.3 mm lower) the retract was refused on it: the run stopped, exit 4 ("retract
    did not get back: tool_stick with cell (1, 2, 1)"). The line again from where it stopped,
    with the cell its stick now rests in open to it, gets back; the run goes on to classify
    every learnable cell, nothing against the truth, no arm contact."""
    said = _refusals_of_the_way_back(monkeypatch)
    r = measure(drawn_world("table", 6))
    assert any("on again from where it stopped" in s for s in said), said
    assert r["missed_learnable"] == []
    assert r["against_truth"] == []
    assert r["arm_contacts"] == 0


def test_without_the_line_again_the_joint_path_back_gets_out(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The same refusal with the line not tried again: the joint move back to the pose the
    probe started from (checked every step, the same cells open) gets the stick out."""
    monkeypatch.setattr(retract_again, "LINE_TRIES", 0)
    said = _refusals_of_the_way_back(monkeypatch)
    r = measure(drawn_world("table", 6))
    assert any("back by the joint path" in s for s in said), said
    assert r["missed_learnable"] == []
    assert r["against_truth"] == []
    assert r["arm_contacts"] == 0
