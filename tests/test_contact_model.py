"""The simulated world pushes back on the stick like a spring on penetration."""

import numpy as np
import pytest

from hapex.core.world import Box, World
from hapex.sim.contact import LEVER, dome_force, stick_contact

WALL = World("wall", (Box((1.0, -1.0, -1.0), (1.2, 1.0, 1.0), "wall"),))
K = 2000.0


def test_no_force_without_penetration():
    c = stick_contact(WALL, np.array([0.6, 0, 0]), np.array([0.98, 0, 0]), 0.006, K)
    assert c.depth_m == 0.0 and np.allclose(c.force_base_n, 0.0)


def test_axial_push_into_a_wall_is_a_spring_along_the_face_normal():
    # Tip 4 mm into the wall, plus the 6 mm radius of the blunt end.
    c = stick_contact(WALL, np.array([0.7, 0, 0]), np.array([1.004, 0, 0]), 0.006, K)
    assert c.depth_m == pytest.approx(0.010, abs=1e-6)
    assert c.force_base_n == pytest.approx([-K * 0.010, 0, 0], abs=1e-6)
    assert c.box == "wall"


def test_lateral_contact_on_the_stick_body():
    post = World("post", (Box((0.79, 0.003, -1.0), (0.81, 0.2, 1.0), "post"),))
    c = stick_contact(post, np.array([0.6, 0, 0]), np.array([0.9, 0, 0]), 0.006, K)
    assert c.depth_m == pytest.approx(0.003, abs=1e-4)
    assert c.force_base_n[1] < 0 and abs(c.force_base_n[0]) < 1e-9


def test_lever_reverses_lateral_and_keeps_axial():
    R = np.eye(3)
    f = dome_force(R, np.array([1.0, 2.0, 3.0]))
    assert f == pytest.approx([-1.0, -2.0, 3.0])
    assert np.allclose(LEVER @ LEVER, np.eye(3))


def test_the_push_direction_is_recovered_from_what_the_dome_reads() -> None:
    """The world's push on the stick, across its axis, from the reading the contact model
    gives (the lever reverses it at the dome): what backing off sideways relies on."""
    from hapex.core.stick_force import lateral_push_base

    rng = np.random.default_rng(3)
    for _ in range(20):
        a, b, c = rng.uniform(-np.pi, np.pi, 3)
        ca, sa, cb, sb, cc, sc = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(c), np.sin(c)
        R = (
            np.array([[ca, -sa, 0], [sa, ca, 0], [0, 0, 1]])
            @ np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
            @ np.array([[1, 0, 0], [0, cc, -sc], [0, sc, cc]])
        )
        push = rng.normal(size=3)
        across = push - (push @ R[:, 2]) * R[:, 2]
        got = lateral_push_base(R, dome_force(R, push))
        assert got is not None
        assert np.allclose(got, across / np.linalg.norm(across), atol=1e-9)
    assert lateral_push_base(np.eye(3), (0.0, 0.0, 5.0)) is None
