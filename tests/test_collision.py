"""The collision scene refuses what the arm may not touch and lets the stick into its cell."""

from dataclasses import dataclass
from enum import Enum

import numpy as np

from hapex.core.collision import BODY, CollisionScene
from hapex.core.grid import GridSpec


class P(Enum):
    ARM = "arm"
    STICK = "stick"


@dataclass(frozen=True)
class Cap:
    name: str
    part: P
    a_m: tuple
    b_m: tuple
    radius_m: float


GRID = GridSpec.placed((3, 3, 2), 0.1, first_layer_x_m=0.5, bottom_z_m=0.1)
BODY_MIN, BODY_MAX = (-0.5, -0.3, -0.4), (0.2, 0.3, -0.02)


def scene() -> CollisionScene:
    return CollisionScene(GRID, BODY_MIN, BODY_MAX, body_exempt=("base",))


def stick_into(cell) -> Cap:
    c = np.array(GRID.center_m(cell))
    return Cap("stick", P.STICK, tuple(c - [0.3, 0, 0]), tuple(c), 0.006)


def test_every_unknown_cell_is_an_obstacle_until_known_free():
    s = scene()
    assert len(s.obstacle_cells) == GRID.cell_count
    r = s.check([stick_into((1, 1, 0))])
    assert r.collides and r.hits[0].obstacle == (1, 1, 0)


def test_target_cell_is_open_to_the_stick_only():
    s = scene()
    stick = stick_into((1, 1, 0))
    assert not s.check([stick], open_cell=(1, 1, 0)).collides
    arm = Cap("link_6", P.ARM, stick.a_m, stick.b_m, 0.006)
    r = s.check([arm], open_cell=(1, 1, 0))
    assert r.collides and r.hits[0].obstacle == (1, 1, 0)


def test_stick_crossing_a_second_unknown_cell_is_refused():
    s = scene()
    # Tip in (1,1,1): the stick passes through (1,1,0), which is still unknown.
    r = s.check([stick_into((1, 1, 1))], open_cell=(1, 1, 1))
    assert [h.obstacle for h in r.hits] == [(1, 1, 0)]
    s.set_free((1, 1, 0))
    assert not s.check([stick_into((1, 1, 1))], open_cell=(1, 1, 1)).collides
    s.set_obstacle((1, 1, 0))  # occupied again (for example a contact was found)
    assert s.check([stick_into((1, 1, 1))], open_cell=(1, 1, 1)).collides


def test_narrow_phase_not_just_bounding_boxes():
    s = scene()
    # A thin diagonal capsule whose AABB overlaps cell (0,0,0) but whose body passes clear.
    lo, hi = GRID.cell_bounds_m((0, 0, 0))
    a = (lo[0] - 0.02, hi[1] + 0.03, lo[2] - 0.03)
    b = (hi[0] + 0.03, hi[1] + 0.03, hi[2] + 0.03)
    s.sync_free([i for i in GRID.indices() if i != (0, 0, 0)])
    assert not s.check([Cap("link_4", P.ARM, a, b, 0.005)]).collides


def test_robot_body_and_exemptions():
    s = scene()
    inside = Cap("link_2", P.ARM, (0.0, 0.0, -0.1), (0.0, 0.0, 0.1), 0.04)
    assert s.check([inside]).hits[0].obstacle == BODY
    base = Cap("base", P.ARM, (0.0, 0.0, -0.1), (0.0, 0.0, 0.1), 0.04)
    assert not s.check([base]).collides


def _fcl_alone(monkeypatch, sc, caps, opens):
    """The hits of fcl alone: no distance screen, nothing remembered."""
    import math

    with monkeypatch.context() as m:
        m.setattr(sc, "_clearance", lambda *a, **k: -math.inf)
        m.setattr(sc, "_memo", type(sc._memo)())
        return sc.check_open(caps, opens).hits


def test_the_distance_screen_spares_fcl_only_where_fcl_finds_nothing(monkeypatch):
    """The arm's own capsules at random joint angles near home, against random sets of
    obstacle cells with random cells open to the stick: the hits (and their order) with the
    screen before fcl are those of fcl alone, near and in contact alike."""
    from hapex.config import load_profile
    from hapex.core.collision_screen import clear_of_cells
    from hapex.core.kinematics import ArmModel

    profile = load_profile("sim")
    m = ArmModel.from_profile(profile)
    rng = np.random.default_rng(7)
    g = GridSpec.placed((6, 6, 3), 0.06, first_layer_x_m=0.5, bottom_z_m=0.05)
    lo, hi = m.body_box()
    cells = list(g.indices())
    screened = {"cleared": 0, "hits": 0}
    for trial in range(6):
        sc = CollisionScene(
            g, lo, hi, body_exempt=m.body_exempt_capsules(), cell_inset_m=0.001 * (trial % 2)
        )
        sc.sync_free([c for c in cells if rng.random() < (0.3, 0.7, 0.95)[trial % 3]])
        for _ in range(60):
            caps = m.collision_capsules(np.asarray(profile.home_rad) + rng.normal(0, 0.5, 6))
            opens = {cells[int(i)] for i in rng.integers(0, len(cells), int(rng.integers(0, 3)))}
            with_screen = sc.check_open(caps, opens).hits
            plain = _fcl_alone(monkeypatch, sc, caps, opens)
            assert with_screen == plain
            screened["hits"] += len(plain)
            sticks = [c for c in caps if c.part.value == "stick"]
            screened["cleared"] += sum(
                clear_of_cells(
                    np.asarray(c.a_m),
                    np.asarray(c.b_m),
                    c.radius_m,
                    (0, 5, 0, 5, 0, 2),
                    sc._mask,
                    g,
                    sc._cell_side_m,
                    opens,
                )  # fmt: skip
                for c in sticks
            )
    # Both kinds were seen: configurations in contact and sticks the screen cleared.
    assert screened["hits"] > 10 and screened["cleared"] > 10, screened


def test_capsules_remembered_clear_are_clear(monkeypatch):
    """Random walks of the arm in small steps (so that the scene's memo of clear capsules
    serves most checks) through a grid whose cells are made free and obstacles again, with
    the cells open to the stick changing: every check gives the hits of fcl alone, in order."""
    from hapex.config import load_profile
    from hapex.core.kinematics import ArmModel

    profile = load_profile("sim")
    m = ArmModel.from_profile(profile)
    rng = np.random.default_rng(11)
    g = GridSpec.placed((6, 6, 3), 0.06, first_layer_x_m=0.5, bottom_z_m=0.05)
    lo, hi = m.body_box()
    cells = list(g.indices())
    seen = {"remembered": 0, "hits": 0, "checks": 0}
    for _trial in range(3):
        sc = CollisionScene(g, lo, hi, body_exempt=m.body_exempt_capsules())
        sc.sync_free([c for c in cells if rng.random() < 0.6])
        # The stick's tip in a random cell of the grid, the arm around it.
        start = cells[int(rng.integers(len(cells)))]
        ik = m.ik_tip(np.asarray(g.center_m(start)), np.asarray(profile.home_rad))
        q = ik.q
        opens = {start}
        for _ in range(150):
            q = q + rng.normal(0, 0.004, 6)
            if rng.random() < 0.05:
                c = cells[int(rng.integers(len(cells)))]
                (sc.set_free if rng.random() < 0.5 else sc.set_obstacle)(c)
            if rng.random() < 0.05:
                opens = {cells[int(rng.integers(len(cells)))]}
            caps = m.collision_capsules(q)
            before = sum(len(v) for v in sc._memo._entries.values())
            got = sc.check_open(caps, opens).hits
            seen["remembered"] += before > 0 and len(got) == 0
            plain = _fcl_alone(monkeypatch, sc, caps, opens)
            assert got == plain
            seen["hits"] += len(plain)
            seen["checks"] += 1
    assert seen["hits"] > 10 and seen["remembered"] > 100, seen
