"""The per-cell IK table: seeded cell to cell, continuous, honest about every unreached cell."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest

from hapex.config import load_profile
from hapex.core.grid import GridSpec
from hapex.core.kinematics import ArmModel
from hapex.core.reach import ReachReason, ReachSettings, compute_reach
from hapex.core.segment_geometry import segment_box_distance_m, segment_segment_distance_m


@pytest.fixture(scope="module")
def model():
    return ArmModel.from_profile(load_profile("sim"))


@pytest.fixture(scope="module")
def reach(model):
    prof = model.profile
    settings = ReachSettings(min_singular_value=prof.motion.singular_value_min)
    return compute_reach(model, prof.grid.spec(), np.array(prof.ready_rad), settings)


def test_sim_profile_reaches_at_least_95_percent_of_its_grid(reach):
    assert reach.grid.shape == (10, 10, 6)
    assert reach.in_reach_count + reach.out_of_reach_count == 600
    assert reach.fraction_in_reach >= 0.95


def test_a_profile_without_geometry_sections_gets_the_sim_geometry():
    # A hardware profile that only names drivers (profiles/jaco2-usb.toml) must inherit the
    # placement that was measured, not some other default.
    from hapex.config import Profile

    bare, sim = Profile(name="bare"), load_profile("sim")
    assert bare.tool == sim.tool
    assert bare.grid == sim.grid
    assert bare.arm == sim.arm
    assert bare.body == sim.body


def test_every_in_reach_cell_holds_a_solution_that_puts_the_tip_on_its_centre(reach, model):
    R = model.exploring_rotation()
    for idx, cell in reach.cells.items():
        if not cell.in_reach:
            assert cell.q is None
            assert cell.reason is not ReachReason.IN_REACH
            continue
        assert cell.q is not None
        T = model.fk_tip(cell.q)
        assert np.linalg.norm(T[:3, 3] - np.array(reach.grid.center_m(idx))) < 1e-4
        assert np.linalg.norm(pin.log3(T[:3, :3].T @ R)) < 1e-3
        assert model.within_limits(cell.q)


def test_neighbouring_cells_have_neighbouring_solutions(reach, model):
    # Seeded cell to cell: no branch flips, no joint-1 turnarounds between face neighbours.
    pairs = list(reach.neighbour_pairs())
    assert len(pairs) > 1000
    worst_j1 = max(abs(model.joint_delta(reach.cells[a].q, reach.cells[b].q)[0]) for a, b in pairs)
    # Joint 1 turns fastest near the grid's top corner close to the wrist singularity (about
    # 35 degrees between 6 cm cells there); a branch flip would be about 180 degrees.
    assert worst_j1 < math.radians(45.0)
    assert reach.max_neighbour_step_rad(model) < math.radians(60.0)


def test_the_table_is_deterministic(model, reach):
    prof = model.profile
    again = compute_reach(
        model,
        prof.grid.spec(),
        np.array(prof.ready_rad),
        ReachSettings(min_singular_value=prof.motion.singular_value_min),
    )
    assert again.reason_counts() == reach.reason_counts()
    for idx, cell in reach.cells.items():
        other = again.cells[idx]
        assert (cell.q is None) == (other.q is None)
        if cell.q is not None and other.q is not None:
            assert np.array_equal(cell.q, other.q)


def test_cells_beyond_the_arm_are_out_of_reach_with_a_reason(model):
    # A column of cells running from the grid out to 2 m: the far ones cannot be reached.
    grid = GridSpec(shape=(1, 1, 25), cell_size_m=0.06, origin_m=(0.55, -0.03, 0.2))
    table = compute_reach(model, grid, np.array(model.profile.ready_rad))
    assert table.is_in_reach((0, 0, 0))
    assert not table.is_in_reach((0, 0, 24))
    reasons = {c.reason for c in table.cells.values() if not c.in_reach}
    assert ReachReason.IK_NOT_CONVERGED in reasons
    assert reasons <= {
        ReachReason.IK_NOT_CONVERGED,
        ReachReason.JOINT_LIMITS,
        ReachReason.SINGULAR,
        ReachReason.NOT_CONNECTED,
    }
    # In reach means contiguous from the start: nothing beyond the first failure.
    first_out = min(d for (_, _, d), c in table.cells.items() if not c.in_reach)
    assert all(not table.is_in_reach((0, 0, d)) for d in range(first_out, 25))


def test_a_cell_whose_solution_puts_the_forearm_in_the_body_is_refused(model):
    prof = model.profile
    grid = GridSpec(shape=(1, 1, 1), cell_size_m=0.06, origin_m=(0.78, -0.03, 0.17))
    free = compute_reach(model, grid, np.array(prof.ready_rad))
    assert free.is_in_reach((0, 0, 0))
    q = free.q_of((0, 0, 0))
    forearm = next(c for c in model.collision_capsules(q) if c.name == "link_3")
    mid = (forearm.a_m + forearm.b_m) / 2.0
    # A robot whose body reaches up around that forearm (and nowhere near the stick).
    body = dataclasses.replace(prof.body, min_m=tuple(mid - 0.05), max_m=tuple(mid + 0.05))
    bulky = ArmModel.from_profile(dataclasses.replace(prof, body=body))
    table = compute_reach(bulky, grid, np.array(prof.ready_rad))
    assert table.cells[(0, 0, 0)].reason is ReachReason.BODY_COLLISION
    assert table.q_of((0, 0, 0)) is None


def test_segment_distances():
    o, x = np.zeros(3), np.array([1.0, 0.0, 0.0])
    assert segment_segment_distance_m(
        o, x, np.array([0.5, 1.0, 0.0]), np.array([0.5, 1.0, 1.0])
    ) == pytest.approx(1.0)
    assert segment_segment_distance_m(
        o, x, np.array([2.0, 0.0, 0.0]), np.array([3.0, 0.0, 0.0])
    ) == pytest.approx(1.0)
    assert segment_segment_distance_m(
        o, x, np.array([0.5, -1.0, 0.0]), np.array([0.5, 1.0, 0.0])
    ) == pytest.approx(0.0)
    lo, hi = np.array([0.0, 0.0, 0.0]), np.array([1.0, 1.0, 1.0])
    assert segment_box_distance_m(
        np.array([-1.0, 0.5, 2.0]), np.array([2.0, 0.5, 2.0]), lo, hi
    ) == pytest.approx(1.0, abs=3e-3)
    assert (
        segment_box_distance_m(np.array([-1.0, 0.5, 0.5]), np.array([2.0, 0.5, 0.5]), lo, hi) == 0.0
    )
