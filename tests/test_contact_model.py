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
