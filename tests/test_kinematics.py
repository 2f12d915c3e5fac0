"""The JACO2 model: URDF forward kinematics against the DSP's DH table, the real arm's reported
home pose, the Jacobian, IK round trips and continuity, capsules and the profile-driven tool."""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from hapex.config import PROFILES_DIR, load_profile
from hapex.core.arm_urdf import collision_cylinders, profile_urdf_xml, read_urdf
from hapex.core.kinematics import ArmModel, IKStatus, Part, _norm, wrap_pi
from hapex.errors import ConfigError

HOME_DEG = (275.3, 167.6, 57.4, 240.8, 82.8, 75.8)
HOME_REPORTED_M = np.array([0.2123, -0.2572, 0.5096])  # kinova-ros motion_plan.cpp
CANDLE_DEG = (0.0, 180.0, 180.0, 0.0, 0.0, 0.0)


def dh_fk(q: np.ndarray) -> np.ndarray:
    """T_base_6 from the classic DH table in the JACO2 DSP (hardware.md section 2), numpy only.

    Each row: Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    aa = math.radians(30.0)
    D1, D2, D3, D4, D5, D6, e2 = 0.2755, 0.4100, 0.2073, 0.0741, 0.0741, 0.1600, 0.0098
    d4b = D3 + D4 * math.sin(aa) / math.sin(2 * aa)
    d5b = (D4 + D5) * math.sin(aa) / math.sin(2 * aa)
    d6b = D5 * math.sin(aa) / math.sin(2 * aa) + D6
    rows = [
        (math.pi / 2, 0.0, D1, -q[0]),
        (math.pi, D2, 0.0, q[1] - math.pi / 2),
        (math.pi / 2, 0.0, -e2, q[2] + math.pi / 2),
        (math.pi / 3, 0.0, -d4b, q[3]),
        (math.pi / 3, 0.0, -d5b, q[4] - math.pi),
        (math.pi, 0.0, -d6b, q[5] + math.pi / 2),
    ]
    T = np.eye(4)
    for alpha, a, d, theta in rows:
        ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
        T = T @ np.array(
            [
                [ct, -st * ca, st * sa, a * ct],
                [st, ct * ca, -ct * sa, a * st],
                [0.0, sa, ca, d],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
    return T


@pytest.fixture(scope="module")
def sim_profile():
    return load_profile("sim")


@pytest.fixture(scope="module")
def model(sim_profile):
    return ArmModel.from_profile(sim_profile)


def test_model_has_six_joints_with_the_jaco2_limits(model):
    assert model.nq == 6
    assert model.continuous == (True, False, False, True, True, True)
    assert np.all(np.isinf(model.lower_rad[[0, 3, 4, 5]]))
    assert np.all(np.isinf(model.upper_rad[[0, 3, 4, 5]]))
    assert np.degrees(model.lower_rad[1:3]) == pytest.approx([47.0, 19.0])
    assert np.degrees(model.upper_rad[1:3]) == pytest.approx([313.0, 341.0])
    assert np.degrees(model.velocity_limit_rad_s) == pytest.approx([36, 36, 36, 48, 48, 48])


def test_urdf_fk_matches_the_dh_table_at_1000_random_configurations(model):
    rng = np.random.default_rng(20261213)
    worst_pos_m, worst_rot_rad = 0.0, 0.0
    for _ in range(1000):
        q = rng.uniform(-2 * np.pi, 2 * np.pi, 6)
        T = model.fk_ee(q)
        D = dh_fk(q)
        worst_pos_m = max(worst_pos_m, float(np.linalg.norm(T[:3, 3] - D[:3, 3])))
        worst_rot_rad = max(worst_rot_rad, float(np.linalg.norm(pin.log3(T[:3, :3].T @ D[:3, :3]))))
    assert worst_pos_m < 1e-4
    assert worst_rot_rad < 1e-6


def test_fk_at_factory_home_lands_on_the_pose_the_real_arm_reported(model):
    p = model.fk_ee(np.radians(HOME_DEG))[:3, 3]
    assert np.linalg.norm(p - HOME_REPORTED_M) < 0.005


def test_candle_points_the_arm_straight_up(model):
    T = model.fk_ee(np.radians(CANDLE_DEG))
    # Straight up: the end effector sits above the base at D1 + D2 + D3 + 2 D4 cos(30 deg) + D6
    # (the two wrist links lean 30 degrees off the vertical), tool axis up.
    assert T[0, 3] == pytest.approx(0.0, abs=1e-3)
    assert abs(T[1, 3]) < 0.07  # the 60-degree wrist and e2 offset it sideways a little
    vertical_m = 0.2755 + 0.41 + 0.2073 + 2 * 0.0741 * math.cos(math.radians(30.0)) + 0.16
    assert T[2, 3] == pytest.approx(vertical_m, abs=2e-4)
    assert T[:3, 2] == pytest.approx([0.0, 0.0, 1.0], abs=1e-6)
    tip = model.fk_tip(np.radians(CANDLE_DEG))
    stick = model.profile.tool.sensor_offset_m + model.profile.tool.stick_length_m
    assert tip[:3, 3] == pytest.approx(T[:3, 3] + np.array([0.0, 0.0, stick]), abs=1e-9)


def test_sensor_and_tip_lie_on_the_end_effector_z_axis(model, sim_profile):
    rng = np.random.default_rng(3)
    tool = sim_profile.tool
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 6)
        T_ee, T_s, T_t = model.fk_ee(q), model.fk_sensor(q), model.fk_tip(q)
        z = T_ee[:3, 2]
        assert T_s[:3, 3] == pytest.approx(T_ee[:3, 3] + tool.sensor_offset_m * z, abs=1e-9)
        assert T_t[:3, 3] == pytest.approx(T_s[:3, 3] + tool.stick_length_m * z, abs=1e-9)
        assert T_t[:3, :3] == pytest.approx(T_ee[:3, :3], abs=1e-9)


def test_tip_jacobian_matches_finite_differences(model):
    rng = np.random.default_rng(5)
    h = 1e-6
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, 6)
        J = model.tip_jacobian(q)
        T0 = model.fk_tip(q)
        num = np.zeros((6, 6))
        for i in range(6):
            dq = np.zeros(6)
            dq[i] = h
            T1 = model.fk_tip(q + dq)
            num[:3, i] = (T1[:3, 3] - T0[:3, 3]) / h
            num[3:, i] = pin.log3(T1[:3, :3] @ T0[:3, :3].T) / h
        assert np.allclose(J, num, atol=1e-5)


def test_fk_cache_never_serves_a_stale_pose(model):
    q = np.radians(HOME_DEG)
    a = model.fk_tip(q)
    q2 = q.copy()
    q2[0] += 0.1
    b = model.fk_tip(q2)
    assert not np.allclose(a, b)
    q2[0] -= 0.1  # mutate the caller's array back: the model must notice
    assert model.fk_tip(q2) == pytest.approx(a)


def test_exploring_rotation_follows_the_documented_convention(sim_profile):
    def rot(pitch, yaw, roll):
        tool = dataclasses.replace(sim_profile.tool, pitch_deg=pitch, yaw_deg=yaw, roll_deg=roll)
        return ArmModel.from_profile(dataclasses.replace(sim_profile, tool=tool))

    R = rot(0.0, 0.0, 0.0).exploring_rotation()
    assert R[:, 2] == pytest.approx([1, 0, 0], abs=1e-12)  # stick forward
    assert R[:, 0] == pytest.approx([0, 0, -1], abs=1e-12)  # tip x down
    R = rot(30.0, 0.0, 0.0).exploring_rotation()
    assert R[:, 2] == pytest.approx([math.cos(math.radians(30)), 0, -0.5], abs=1e-12)
    R = rot(0.0, 40.0, 0.0).exploring_rotation()
    assert R[:, 2] == pytest.approx(
        [math.cos(math.radians(40)), math.sin(math.radians(40)), 0], abs=1e-12
    )
    R = rot(0.0, 0.0, 90.0).exploring_rotation()
    assert R[:, 2] == pytest.approx([1, 0, 0], abs=1e-12)
    assert R[:, 0] == pytest.approx([0, 1, 0], abs=1e-12)


def _ready(model):
    return np.array(model.profile.ready_rad)


def test_ik_round_trips_at_the_exploring_rotation(model, sim_profile):
    grid = sim_profile.grid.spec()
    q = _ready(model)
    R = model.exploring_rotation()
    for idx in [(5, 5, 3), (2, 7, 1), (8, 3, 4), (5, 9, 5)]:
        target = np.array(grid.center_m(idx))
        r = model.ik_tip(target, q)
        assert r.converged, (idx, r.reason)
        assert r.reason is IKStatus.CONVERGED
        T = model.fk_tip(r.q)
        assert np.linalg.norm(T[:3, 3] - target) < 1e-4
        assert np.linalg.norm(pin.log3(T[:3, :3].T @ R)) < 1e-3
        assert model.within_limits(r.q)


def test_ik_is_continuous_along_a_row_of_cells(model, sim_profile):
    grid = sim_profile.grid.spec()
    q = _ready(model)
    prev = None
    for w in range(grid.shape[0]):
        r = model.ik_tip(np.array(grid.center_m((w, 5, 2))), q)
        assert r.converged
        if prev is not None:
            step = np.abs(model.joint_delta(prev, r.q))
            assert step[0] < math.radians(30.0)  # no joint-1 flip between neighbours
            assert np.max(step) < math.radians(60.0)
        prev = q = r.q


def test_ik_keeps_continuous_joints_within_pi_of_the_seed(model, sim_profile):
    target = np.array(sim_profile.grid.spec().center_m((5, 5, 2)))
    base = model.ik_tip(target, _ready(model)).q
    seed = base + np.array([4 * np.pi, 0.0, 0.0, -2 * np.pi, 2 * np.pi, 6 * np.pi])
    r = model.ik_tip(target, seed)
    assert r.converged
    cont = np.array(model.continuous)
    assert np.all(np.abs(r.q - seed)[cont] <= np.pi + 1e-9)
    assert r.q[1:3] == pytest.approx(base[1:3], abs=1e-4)


def test_ik_is_deterministic(model, sim_profile):
    target = np.array(sim_profile.grid.spec().center_m((3, 4, 2)))
    a = model.ik_tip(target, _ready(model))
    b = model.ik_tip(target, _ready(model))
    assert np.array_equal(a.q, b.q)


def test_ik_reports_an_out_of_reach_target(model):
    r = model.ik_tip(np.array([2.5, 0.0, 0.5]), _ready(model))
    assert not r.converged
    assert r.reason is IKStatus.NOT_CONVERGED
    assert r.position_error_m > 0.5
    assert model.within_limits(r.q)


def test_ik_never_leaves_the_limits_of_joints_2_and_3(model):
    # Right under the shoulder: the elbow would have to fold past its limit.
    r = model.ik_tip(np.array([0.05, 0.0, 0.1]), _ready(model))
    assert not r.converged
    assert r.reason in (IKStatus.JOINT_LIMITS, IKStatus.NOT_CONVERGED)
    assert model.lower_rad[1] <= r.q[1] <= model.upper_rad[1]
    assert model.lower_rad[2] <= r.q[2] <= model.upper_rad[2]


def test_capsules_enclose_links_tool_and_stick(model, sim_profile):
    q = np.radians(HOME_DEG)
    caps = model.collision_capsules(q)
    names = [c.name for c in caps]
    assert names[:6] == ["link_1", "link_2", "link_3", "link_4", "link_5", "link_6"]
    by = {c.name: c for c in caps}
    assert by["tool_stick"].part is Part.STICK
    assert by["tool_handle"].part is Part.TOOL and by["tool_sensor"].part is Part.TOOL
    assert all(by[n].part is Part.ARM for n in names[:6])
    # The upper arm capsule spans the joint-2 to joint-3 axes: 0.41 m.
    assert np.linalg.norm(by["link_2"].b_m - by["link_2"].a_m) == pytest.approx(0.41, abs=1e-9)
    # Arm capsules carry the margin, the stick does not.
    assert by["link_2"].radius_m == pytest.approx(0.045 + sim_profile.arm.link_margin_m)
    assert by["tool_stick"].radius_m == pytest.approx(sim_profile.tool.stick_radius_m)
    # The stick capsule runs from the sensor to the tip.
    assert by["tool_stick"].a_m == pytest.approx(model.fk_sensor(q)[:3, 3], abs=1e-9)
    assert by["tool_stick"].b_m == pytest.approx(model.fk_tip(q)[:3, 3], abs=1e-9)
    # Consecutive links touch: the chain of capsules is connected.
    for a, b in zip(names[:5], names[1:6]):
        ends_a = (by[a].a_m, by[a].b_m)
        ends_b = (by[b].a_m, by[b].b_m)
        gap = min(np.linalg.norm(x - y) for x in ends_a for y in ends_b)
        assert gap < 0.02, (a, b, gap)


def test_body_box_comes_from_the_profile(model, sim_profile):
    lo, hi = model.body_box()
    assert lo == pytest.approx(sim_profile.body.min_m)
    assert hi == pytest.approx(sim_profile.body.max_m)


def test_urdf_on_disk_is_valid_with_the_default_tool():
    xml = read_urdf(PROFILES_DIR / "j2n6s300.urdf")
    root = ET.fromstring(xml)
    assert root.tag == "robot"
    model = pin.buildModelFromXML(xml)  # continuous joints: (cos, sin) pairs
    assert model.njoints == 7
    cyl = {c.link: c for c in collision_cylinders(xml)}
    from hapex.config import ToolConfig

    assert cyl["tool_stick"].length_m == pytest.approx(ToolConfig().stick_length_m)
    assert cyl["tool_stick"].radius_m == pytest.approx(ToolConfig().stick_radius_m)


def test_profile_tool_and_body_rewrite_the_urdf(sim_profile):
    tool = dataclasses.replace(sim_profile.tool, stick_length_m=0.45, stick_radius_m=0.01)
    prof = dataclasses.replace(sim_profile, tool=tool)
    model = ArmModel.from_profile(prof)
    q = np.radians(HOME_DEG)
    d = np.linalg.norm(model.fk_tip(q)[:3, 3] - model.fk_sensor(q)[:3, 3])
    assert d == pytest.approx(0.45, abs=1e-9)
    stick = [c for c in model.collision_capsules(q) if c.part is Part.STICK][0]
    assert stick.radius_m == pytest.approx(0.01)
    xml = profile_urdf_xml(read_urdf(prof.urdf_path), tool, prof.body)
    box = ET.fromstring(xml).find("link[@name='robot_body']/collision/geometry/box")
    assert box is not None
    size = [float(v) for v in box.get("size", "").split()]
    assert size == pytest.approx(np.subtract(prof.body.max_m, prof.body.min_m))


def test_nonsense_tool_body_and_grid_are_refused(sim_profile, tmp_path):
    with pytest.raises(ConfigError):
        dataclasses.replace(sim_profile.tool, stick_length_m=-0.1)
    with pytest.raises(ConfigError):
        dataclasses.replace(sim_profile.body, min_m=(0.0, 0.0, 0.0), max_m=(0.1, -0.1, 0.1))
    with pytest.raises(ConfigError):
        dataclasses.replace(sim_profile.grid, cell_size_m=0.0)
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "bad"\n[tool]\nstick_radius_m = 0\n')
    with pytest.raises(ConfigError, match="stick_radius_m"):
        load_profile(str(bad))


def test_joint_delta_compares_continuous_joints_modulo_2pi(model):
    a = np.radians([10.0, 100.0, 100.0, 350.0, 0.0, 440.8])
    b = np.radians([370.0, 110.0, 90.0, -10.0, 180.0, 80.8])
    d = np.degrees(model.joint_delta(a, b))
    assert d == pytest.approx([0.0, 10.0, -10.0, 0.0, -180.0, 0.0], abs=1e-9)
    assert float(np.degrees(wrap_pi(math.radians(190.0)))) == pytest.approx(-170.0)


def test_the_ik_solvers_norm_is_numpys_to_the_bit():
    """``_norm`` (the full-pose IK's error norms, issue 9 seventh session) gives the very
    number ``np.linalg.norm`` gives, on 3-vectors from 1e-12 to 1e3 (the IK's position and
    orientation errors) and on their slices of a 6-vector, as the solver takes them."""
    rng = np.random.default_rng(11)
    for scale in (1e-12, 1e-9, 1e-6, 1e-3, 1.0, 1e3):
        e = rng.normal(scale=scale, size=(4000, 6))
        for row in e:
            for v in (row[:3], row[3:]):
                assert _norm(v) == float(np.linalg.norm(v))
    assert _norm(np.zeros(3)) == 0.0
    assert math.isnan(_norm(np.array([np.nan, 0.0, 0.0])))
