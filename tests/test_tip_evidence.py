"""Was it the tip? (hapex.core.tip_evidence): the directions that may descend, the contact that
confirms itself, and what several descents at one point settle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hapex.core.tip_evidence import (
    CONFIRM_TOLERANCE_M,
    Observation,
    TipEvidence,
    Verdict,
    descent_pitch_refusal,
    independent,
    tip_evident,
)


def _axis(pitch_deg: float, yaw_deg: float) -> np.ndarray:
    p, y = math.radians(pitch_deg), math.radians(yaw_deg)
    return np.array([math.cos(p) * math.cos(y), math.cos(p) * math.sin(y), -math.sin(p)])


def _ax(pitch_deg: float, yaw_deg: float) -> tuple[float, float, float]:
    a = _axis(pitch_deg, yaw_deg)
    return (float(a[0]), float(a[1]), float(a[2]))


D30, D45, D30R, LEVEL45 = _ax(30, 30), _ax(45, 30), _ax(30, -30), _ax(0, 45)


def test_a_stick_pointing_up_does_not_descend() -> None:
    for pitch in (-15.0, -1.0):
        why = descent_pitch_refusal(_axis(pitch, 45.0), 0.0)
        assert why is not None and "root" in why
    for pitch in (0.0, 15.0, 30.0, 90.0):
        assert descent_pitch_refusal(_axis(pitch, -30.0), 0.0) is None
    assert descent_pitch_refusal(_axis(10.0, 0.0), 15.0) is not None  # as a profile sets it


def test_only_an_axial_push_on_a_stick_pointing_straight_down_confirms_itself() -> None:
    down = _axis(90.0, 0.0)
    assert tip_evident(down, lateral_n=0.4, axial_n=4.1, axial_max_deg=10.0)
    assert not tip_evident(down, lateral_n=2.1, axial_n=0.3, axial_max_deg=10.0)  # a side
    assert tip_evident(_axis(82.0, 0.0), 1.0, 4.0, 10.0)
    # tilted 30 degrees down, a tip on a flat top pushes mostly sideways: no proof by itself
    assert not tip_evident(_axis(30.0, 30.0), 2.0, 1.2, 10.0)
    assert not tip_evident(_axis(70.0, 30.0), 1.0, 4.0, 10.0)


def test_one_contact_waits_for_a_second_direction() -> None:
    ev = TipEvidence()
    ev.add(Observation(0, -0.0287, True, axis=D30))
    assert ev.verdict is Verdict.OPEN and ev.confirmed_tip_z_m is None
    assert ev.candidate is not None and ev.candidate.tip_z_m == -0.0287
    ev.add(Observation(0, -0.0290, True, axis=D30))  # the same direction again proves nothing
    assert ev.confirmed_tip_z_m is None


def test_two_directions_that_agree_confirm_the_lower_contact() -> None:
    ev = TipEvidence()
    ev.add(Observation(0, 0.0068, True, axis=D30))
    ev.add(Observation(3, 0.0068 - 0.0008, True, axis=D45))
    assert ev.verdict is Verdict.CONFIRMED
    assert ev.confirmed_tip_z_m == pytest.approx(0.0068 - 0.0008)
    assert ev.refuted == []
    # The shallower stick higher by more than a side of either could make it (1.8 mm at 30
    # and 45 down, less the sinking in): within the tolerance, but no proof.
    ev2 = TipEvidence()
    ev2.add(Observation(0, 0.0068, True, axis=D30))
    ev2.add(Observation(3, 0.0068 - 0.8 * CONFIRM_TOLERANCE_M, True, axis=D45))
    assert ev2.verdict is Verdict.OPEN and ev2.refuted == []


def test_a_lower_contact_or_a_lower_pass_shows_the_higher_contact_was_the_side() -> None:
    ev = TipEvidence()
    ev.add(Observation(0, -0.0287, True, axis=D30))
    ev.add(Observation(1, -0.0374, True, axis=D45))  # lower by more than the tolerance
    assert ev.confirmed_tip_z_m is None
    assert [o.tip_z_m for o in ev.refuted] == [-0.0287]
    assert ev.candidate is not None and ev.candidate.tip_z_m == -0.0374
    ev.add(Observation(2, -0.093, False, axis=D30R))  # a third went down untouched
    assert ev.candidate is None and ev.confirmed_tip_z_m is None
    assert len(ev.refuted) == 2
    assert ev.lowest_passed_m == -0.093


def test_a_higher_contact_does_not_confirm_nor_unseat_a_lower_one() -> None:
    ev = TipEvidence()
    ev.add(Observation(0, -0.0416, True, axis=_ax(50, 30)))
    ev.add(Observation(1, -0.0218, True, axis=_ax(15, 30)))
    assert ev.confirmed_tip_z_m is None
    assert ev.candidate is not None and ev.candidate.tip_z_m == -0.0416
    ev.add(Observation(2, -0.0410, True, axis=D30))
    assert ev.confirmed_tip_z_m == -0.0416


def test_an_axial_contact_straight_down_stands_alone() -> None:
    ev = TipEvidence()
    ev.add(Observation(4, 0.1201, True, evident=True))
    assert ev.confirmed_tip_z_m == 0.1201


def test_two_level_sticks_do_not_confirm_each_other() -> None:
    """A level stick's side lies flat on a box top under its body and reads the top's very
    height: two level sticks over one top agree on it though the tip hangs over the floor."""
    ev = TipEvidence()
    ev.add(Observation(0, -0.0846, True, axis=LEVEL45))
    assert not ev.confirms(np.asarray(_ax(0, -45))) and ev.confirms(np.asarray(_ax(30, 45)))
    ev.add(Observation(1, -0.0846, True, axis=_ax(0, -45)))
    assert ev.confirmed_tip_z_m is None
    ev.add(Observation(2, -0.0851, True, axis=_ax(30, 45)))
    assert ev.confirmed_tip_z_m == -0.0851


def test_mirrored_sticks_do_not_confirm_each_other() -> None:
    """Box family seed 15: 30 down / 30 left and 30 down / 30 right both met one box edge
    across the grid's depth with their sides, 2.5 cm behind the point, at one height (0.0216
    and 0.0220 m, 2.3 cm over the true top): mirrored about the edge's normal, the edge is as
    far along both bodies."""
    ev = TipEvidence()
    ev.add(Observation(0, 0.0216, True, axis=D30))
    ev.add(Observation(1, 0.0220, True, axis=D30R))
    assert ev.confirmed_tip_z_m is None
    # an edge at distance delta across the heading at angle a rises delta tan(p) / cos(a) over
    # the tip: equal for both whatever delta
    for delta in (0.01, 0.025, 0.05):
        rise = [delta * math.tan(math.radians(30)) / math.cos(math.radians(y)) for y in (30, -30)]
        assert rise[0] == pytest.approx(rise[1])


def test_which_pairs_of_directions_prove_the_tip() -> None:
    assert independent(np.asarray(D30), np.asarray(D45))  # one heading, tangents 0.42 apart
    assert independent(np.asarray(_ax(15, 30)), np.asarray(_ax(50, 30)))
    assert not independent(np.asarray(_ax(45, 30)), np.asarray(_ax(50, 30)))  # 0.19 apart
    assert not independent(np.asarray(D30), np.asarray(D30R))  # mirrored
    assert not independent(np.asarray(D30), np.asarray(_ax(45, -30)))  # some edge matches
    assert independent(np.asarray(_ax(90, 0)), np.asarray(D30R))  # straight down
    assert independent(np.asarray(LEVEL45), np.asarray(_ax(30, 45)))
    # for two headings some edge direction gives both sides one height
    t1, t2 = math.tan(math.radians(30)), math.tan(math.radians(45))
    k = [(t1 / math.cos(math.radians(30 - f)), t2 / math.cos(math.radians(-30 - f)))
         for f in range(-55, 56)]  # fmt: skip
    assert any(a >= b for a, b in k) and any(a <= b for a, b in k)


def test_three_headings_that_agree_confirm() -> None:
    """Three headings confirm where no one straight edge beyond the tip's reach could have met
    their sticks' bodies at their heights: 30 down 30 left and right with 35 down 60 left do
    (an edge explains them no better than 1.4 mm); an agreeing third heading is then sought."""
    ev = TipEvidence()
    ev.add(Observation(0, 0.2497, True, axis=D30))
    ev.add(Observation(1, 0.2493, True, axis=D30R))
    assert ev.confirmed_tip_z_m is None
    assert ev.confirms(np.asarray(_ax(35, 60))) and not ev.confirms(np.asarray(_ax(30, 30)))
    ev.add(Observation(2, 0.2495, True, axis=_ax(35, 60)))
    assert ev.confirmed_tip_z_m == 0.2493


def test_three_headings_one_edge_meets_at_one_height_do_not_confirm() -> None:
    """45 down 30 left, 35 down 60 left and 30 down 30 right: one edge behind the line (its
    normal 20 degrees left of +x) meets the three bodies within 0.6 mm from 8 mm to 1 cm
    behind, within 2.8 mm at 3 cm, measured on a capsule coming down. On main the three
    headings confirmed such contacts (its test of the rule used these very sticks, within
    0.4 mm); not now."""
    from hapex.core.tip_evidence import one_edge_explains

    axes = [_axis(45, 30), _axis(35, 60), _axis(30, -30)]
    at = np.array([0.80, 0.0])
    n = np.array([math.cos(math.radians(20.5)), math.sin(math.radians(20.5))])
    for delta, spread in ((0.008, 0.0006), (0.010, 0.0008), (0.030, 0.0030)):
        zs = [_edge_contact_tip_z(at, a, at - delta * n, n) for a in axes]
        assert min(zs) > 0.1  # the bodies on the edge (the floor at 0, the box 0.20 m high)
        assert max(zs) - min(zs) <= spread
        ev = TipEvidence()
        for k, (z, a) in enumerate(zip(zs, axes, strict=True)):
            ev.add(Observation(k, z, True, axis=tuple(a)))
        assert ev.confirmed_tip_z_m is None, delta
        if delta <= 0.010:
            assert one_edge_explains(zs, [tuple(a) for a in axes])
    ev = TipEvidence()
    ev.add(Observation(0, 0.2497, True, axis=D45))
    ev.add(Observation(1, 0.2493, True, axis=_ax(35, 60)))
    assert not ev.confirms(np.asarray(D30R))


def test_a_request_no_direction_got_onto_the_line_for_tries_the_next() -> None:
    """Before any descent got onto the line (nothing seen), the next direction is any that
    gets anywhere (the benchmark world's request under the overhang is answered at the
    fourth); a confirmation search must not end the retries there."""
    from hapex.runtime.probe_directions import DirectionalProber

    asked: list[float] = []

    class Stub:
        def _deeper(self, at_m, than_m, tried):  # type: ignore[no-untyped-def]
            asked.append(than_m)
            return "next"

    got = DirectionalProber._next(Stub(), (0.78, 0.0), TipEvidence(), {0})  # type: ignore[arg-type]
    assert got == "next" and asked == [math.inf]


def test_the_same_stick_a_little_further_back_confirms_a_flat_top() -> None:
    """A side contact on an edge rises by s tan(p) when the point moves s back along the
    heading, whatever the edge's direction; a tip on a flat top stays."""
    from hapex.core.tip_evidence import SHIFT_TOLERANCE_M, shift_m

    s = shift_m(np.asarray(D30))
    assert s is not None and s * math.tan(math.radians(30)) + 1e-12 >= 3 * SHIFT_TOLERANCE_M
    s15 = shift_m(np.asarray(_ax(15, 30)))
    assert s15 is not None and s15 * math.tan(math.radians(15)) >= 2.5 * SHIFT_TOLERANCE_M
    assert shift_m(np.asarray(LEVEL45)) is None  # a level stick's side does not rise
    assert shift_m(np.asarray(_ax(90, 0))) is None  # straight down confirms itself
    for a_deg in (-50.0, 0.0, 35.0):  # the edge across the heading at angle a
        delta, p = 0.025, math.radians(30)
        k = math.tan(p) / math.cos(math.radians(a_deg))
        back = delta - s * math.cos(math.radians(a_deg))
        assert (delta - back) * k == pytest.approx(s * math.tan(p))  # the rise
    ev = TipEvidence()
    first = Observation(0, 0.0857, True, axis=_ax(35, -60))
    ev.add(first)
    assert not ev.add_shifted(first, 0.0857 + s * math.tan(math.radians(35)))  # a side
    assert ev.confirmed_tip_z_m is None
    assert not ev.add_shifted(first, 0.0857 + 1.6 * SHIFT_TOLERANCE_M)
    assert ev.add_shifted(first, 0.0859)
    assert ev.confirmed_tip_z_m == 0.0857


def _contact_tip_z(
    xy: tuple[float, float], axis: np.ndarray, boxes: list[tuple[tuple, tuple]], r: float = 0.006
) -> float:
    """Where a stick along ``axis`` (a capsule: the tip's sphere and the body, radius ``r``,
    0.30 m long) coming straight down at ``xy`` first meets one of ``boxes`` (min, max): the
    tip's height then (bisection on the capsule's distance to the boxes, the body sampled every
    0.2 mm)."""
    a = np.asarray(axis, float) / float(np.linalg.norm(axis))
    t = np.linspace(0.0, 0.30, 1501)

    def clear(z: float) -> bool:
        pts = np.array([xy[0], xy[1], z]) - t[:, None] * a
        for lo, hi in boxes:
            d = np.maximum(np.maximum(np.asarray(lo) - pts, pts - np.asarray(hi)), 0.0)
            if float(np.min(np.linalg.norm(d, axis=1))) < r:
                return False
        return True

    lo_z, hi_z = -0.2, 0.5
    assert clear(hi_z) and not clear(lo_z)
    for _ in range(40):
        mid = 0.5 * (lo_z + hi_z)
        lo_z, hi_z = (lo_z, mid) if clear(mid) else (mid, hi_z)
    return hi_z


def test_the_same_stick_a_little_further_forward_confirms_a_flat_top_and_no_edge() -> None:
    """The shift test both ways, measured on the geometry of a stick coming down: the body's
    side on the edge of a taller box behind the point falls by s tan(p) when the point moves s
    forward along the heading (rises as much moved back), whatever the heading against the
    edge; the tip on a flat top stays. So a forward shift confirms only the tip's contact."""
    from hapex.core.tip_evidence import SHIFT_TOLERANCE_M, shift_lines, shift_m

    floor = ((0.55, -0.30, -0.40), (0.95, 0.30, 0.0))
    for pitch, yaw in ((15, 30), (30, 30), (30, -30), (50, 30), (35, 60), (50, -30)):
        axis = _axis(pitch, yaw)
        s = shift_m(axis)
        assert s is not None
        at = (0.80, 0.0)
        back, forward = shift_lines(at, axis, s)
        h = axis[:2] / np.linalg.norm(axis[:2])
        assert np.allclose(np.subtract(forward, at), s * h)
        assert np.allclose(np.subtract(back, at), -s * h)
        # A tall box whose edge is 2.5 cm behind the point (the edge along y: at ``yaw`` to
        # the normal of the heading).
        tall = ((0.60, -0.30, -0.40), (at[0] - 0.025, 0.30, 0.20))
        side = [_contact_tip_z(p, axis, [floor, tall]) for p in (at, back, forward)]
        assert side[0] > 0.0 + 0.006 + 0.002  # the body met the edge, not the tip the floor
        rise = s * math.tan(math.radians(pitch))
        assert side[2] == pytest.approx(side[0] - rise, abs=3e-4)  # forward: it falls
        assert side[1] == pytest.approx(side[0] + rise, abs=3e-4)  # back: it rises
        ev = TipEvidence()
        first = Observation(0, side[0], True, axis=tuple(axis))
        ev.add(first)
        assert not ev.add_shifted(first, side[2]) and not ev.add_shifted(first, side[1])
        assert rise >= 2.5 * SHIFT_TOLERANCE_M
        # The tip on a flat top, the same stick: the three agree.
        top = ((0.70, -0.30, -0.40), (0.95, 0.30, 0.05))
        tips = [_contact_tip_z(p, axis, [top]) for p in (at, back, forward)]
        assert tips == pytest.approx([0.056] * 3, abs=1e-4)
        assert ev.add_shifted(first, side[0] + 0.5 * SHIFT_TOLERANCE_M)


def test_a_shift_is_along_the_heading_only() -> None:
    """A shifted descent checks the first only when its line is the first's moved along the
    heading: a line the descent moved into its column across the heading (a side contact on
    an edge square to the heading would stay at its height) is no shift."""
    from hapex.core.tip_evidence import is_shift, shift_lines

    axis = _axis(30, 30)
    first = (0.8038, 0.1290)
    back, forward = shift_lines(first, axis, 0.0078)
    assert is_shift(first, back, axis, 0.0078) and is_shift(first, forward, axis, 0.0078)
    clamped = (back[0], first[1])  # the back line kept inside the column along y
    assert not is_shift(first, clamped, axis, 0.0078)
    assert not is_shift(first, first, axis, 0.0078)
    h = axis[:2] / np.linalg.norm(axis[:2])
    across = (first[0] - 0.0078 * h[1], first[1] + 0.0078 * h[0])
    assert not is_shift(first, across, axis, 0.0078)


def test_a_contact_whose_shift_disagreed_is_not_confirmed_by_a_pair() -> None:
    """Two pitches of one heading over an edge just behind the tip (6 to 10 mm: the tip's
    sphere misses it, the stick's underside does not) touch it at one height, measured on a
    capsule coming down; the shift back sees the edge (the contact rises). A contact whose
    shift disagreed is then not confirmed by such a pair (box family seed 17: answered 2.6 cm
    over the truth so)."""
    from hapex.core.tip_evidence import shift_m

    floor = ((0.55, -0.30, -0.40), (0.95, 0.30, 0.0))
    tall = ((0.60, -0.30, -0.40), (0.80 - 0.007, 0.30, 0.20))  # its edge 7 mm behind in x
    a30, a45 = _axis(30, 30), _axis(45, 30)
    z30 = _contact_tip_z((0.80, 0.0), a30, [floor, tall])
    z45 = _contact_tip_z((0.80, 0.0), a45, [floor, tall])
    assert z30 > 0.19 and z45 > 0.19  # sides: the floor is at 0
    assert abs(z30 - z45) <= CONFIRM_TOLERANCE_M  # the pair agrees on the edge
    assert independent(a30, a45)
    s = shift_m(a30)
    assert s is not None
    h = a30[:2] / np.linalg.norm(a30[:2])
    z_back = _contact_tip_z((0.80 - s * h[0], -s * h[1]), a30, [floor, tall])
    ev = TipEvidence()
    first = Observation(0, z30, True, axis=tuple(a30))
    ev.add(first)
    assert not ev.add_shifted(first, z_back)  # it rose: the side's
    ev.add(Observation(1, z45, True, axis=tuple(a45)))
    assert ev.confirmed_tip_z_m is None and ev.verdict is Verdict.OPEN
    assert not ev.confirms(a45)
    # Without a shift that disagreed, the pair does not confirm either now: the shallower
    # stick is higher by less than the 3 mm tolerance but by more than a tip pair's sinking
    # in could make it (the stick's radius, see test_a_pair_of_one_heading_confirms_no_edge).
    ev2 = TipEvidence()
    ev2.add(Observation(0, z30, True, axis=tuple(a30)))
    ev2.add(Observation(1, z45, True, axis=tuple(a45)))
    assert ev2.confirmed_tip_z_m is None
    # A shifted descent without a contact (stopped above it) refutes nothing: a tip pair on a
    # flat top still confirms after one.
    ev3 = TipEvidence()
    o = Observation(0, 0.0561, True, axis=tuple(a30))
    ev3.add(o)
    assert not ev3.add_shifted(o, None)
    ev3.add(Observation(1, 0.0560, True, axis=tuple(a45)))
    assert ev3.confirmed_tip_z_m == 0.0560


def test_a_pair_of_one_heading_confirms_no_edge_beyond_the_tips_reach() -> None:
    """Two pitches of one heading over the edge of a taller box behind the point, measured on
    a capsule coming down (0.3 mm sinking in either way): for edges from 8 mm (the tip's radius
    and PAIR_REACH_M) to 4 cm behind the line, square to the heading and at 30 and 60 degrees
    to it, the pair never confirms (on main the 3 mm tolerance confirmed 30 and 45 down over an
    edge 6 to 10 mm behind: box family seed 17); the same pairs on a flat top confirm."""
    from hapex.core.tip_evidence import PAIR_REACH_M, pair_side_step_m

    r = 0.006
    pairs = [((30, 30), (45, 30)), ((15, -30), (50, -30)), ((15, 30), (30, 30)),
             ((30, -30), (50, -30)), ((15, 30), (45, 30))]  # fmt: skip
    assert pair_side_step_m(30, 45) == pytest.approx(0.0018, abs=1e-4)
    assert not independent(np.asarray(_ax(45, 30)), np.asarray(_ax(50, 30)))
    at = np.array([0.80, 0.0])
    for (p1, y1), (p2, y2) in pairs:
        a1, a2 = _axis(p1, y1), _axis(p2, y2)
        assert independent(a1, a2)
        h = a1[:2] / np.linalg.norm(a1[:2])
        for turn in (0.0, 30.0, -60.0):  # the edge's normal against the heading
            c, s_ = math.cos(math.radians(turn)), math.sin(math.radians(turn))
            n = np.array([h[0] * c - h[1] * s_, h[0] * s_ + h[1] * c])
            for delta in (r + PAIR_REACH_M, 0.010, 0.015, 0.03):
                z1 = _edge_contact_tip_z(at, a1, at - delta * n, n)
                z2 = _edge_contact_tip_z(at, a2, at - delta * n, n)
                assert min(z1, z2) > 0.0 + r + 0.002  # sides: the floor is at 0
                for sink1, sink2 in ((0.0, 0.0), (0.0003, 0.0), (0.0, 0.0003)):
                    ev = TipEvidence()
                    ev.add(Observation(0, z1 - sink1, True, axis=tuple(a1)))
                    ev.add(Observation(1, z2 - sink2, True, axis=tuple(a2)))
                    assert ev.confirmed_tip_z_m is None, (p1, y1, p2, y2, turn, delta)
        top = ((0.70, -0.30, -0.40), (0.95, 0.30, 0.05))
        ev = TipEvidence()
        ev.add(Observation(0, _contact_tip_z(tuple(at), a1, [top]), True, axis=tuple(a1)))
        ev.add(Observation(1, _contact_tip_z(tuple(at), a2, [top]) - 0.0004, True, axis=tuple(a2)))
        assert ev.confirmed_tip_z_m == pytest.approx(0.056 - 0.0004, abs=2e-4)


def _edge_contact_tip_z(
    xy: np.ndarray, axis: np.ndarray, edge_xy: np.ndarray, n: np.ndarray, r: float = 0.006
) -> float:
    """:func:`_contact_tip_z` over the floor (top at 0) and a box 0.20 m high filling the ground
    behind the edge through ``edge_xy`` square to ``n`` (away from ``n``), any direction."""
    a = np.asarray(axis, float) / float(np.linalg.norm(axis))
    t = np.linspace(0.0, 0.30, 1501)

    def clear(z: float) -> bool:
        pts = np.array([xy[0], xy[1], z]) - t[:, None] * a
        if float(np.min(pts[:, 2])) < r:
            return False
        u = np.maximum((pts[:, :2] - edge_xy) @ n, 0.0)
        dz = np.maximum(pts[:, 2] - 0.20, 0.0)
        return float(np.min(np.hypot(u, dz))) >= r

    lo_z, hi_z = -0.2, 0.5
    for _ in range(40):
        mid = 0.5 * (lo_z + hi_z)
        lo_z, hi_z = (lo_z, mid) if clear(mid) else (mid, hi_z)
    return hi_z


def test_contacts_down_two_lines_neither_confirm_nor_refute_each_other() -> None:
    """Two columns' lines (a request near a column's edge, 1.2 cm apart): heights of two
    places. A pair of one heading that would confirm on one line does not across two, and a
    lower descent down the other line does not unseat a contact."""
    from hapex.core.tip_evidence import same_line

    a, b = (0.7710, -0.0344), (0.7832, -0.0344)
    ev = TipEvidence()
    ev.add(Observation(0, 0.2071, True, axis=D30, line_m=a))
    ev.add(Observation(1, 0.2068, True, axis=D45, line_m=b))
    assert ev.confirmed_tip_z_m is None
    ev.add(Observation(2, 0.1500, False, axis=D30R, line_m=b))  # down line b, untouched
    assert [o.line_m for o in ev.standing] == [a]
    assert ev.confirms(np.asarray(D45), line_m=a) and not ev.confirms(np.asarray(D45), line_m=b)
    ev.add(Observation(3, 0.2066, True, axis=D45, line_m=(a[0] + 0.0003, a[1])))
    assert ev.confirmed_tip_z_m == 0.2066
    assert same_line(ev.confirmed_line_m, a) and not same_line(ev.confirmed_line_m, b)
