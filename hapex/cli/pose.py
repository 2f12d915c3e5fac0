"""``hapex pose``: forward kinematics of given joint angles (end effector and stick tip)."""

from __future__ import annotations

import json
import math

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from hapex.cli.options import DEFAULT_PROFILE, load_profile, parse_floats
from hapex.core.kinematics import ArmModel


def euler_xyz_rad(R: np.ndarray) -> tuple[float, float, float]:
    """Angles ``(a, b, c)`` with ``R = Rx(a) Ry(b) Rz(c)``: the Kinova API's Cartesian
    orientation convention (ThetaX, ThetaY, ThetaZ), radians."""
    b = math.asin(max(-1.0, min(1.0, float(R[0, 2]))))
    if abs(float(R[0, 2])) < 1.0 - 1e-12:
        a = math.atan2(-float(R[1, 2]), float(R[2, 2]))
        c = math.atan2(-float(R[0, 1]), float(R[0, 0]))
    else:  # gimbal lock: only a + c (or a - c) is defined; put it all in a
        a = math.atan2(float(R[2, 1]), float(R[1, 1]))
        c = 0.0
    return a, b, c


def pose_report(model: ArmModel, q_rad: np.ndarray) -> dict[str, object]:
    """The JSON-ready pose of ``q_rad``: frames in the arm base frame, metres."""
    T_ee = model.fk_ee(q_rad)
    T_tip = model.fk_tip(q_rad)
    T_sensor = model.fk_sensor(q_rad)
    return {
        "joints_deg": [math.degrees(v) for v in q_rad],
        "end_effector_m": [float(v) for v in T_ee[:3, 3]],
        "end_effector_R": [[float(v) for v in row] for row in T_ee[:3, :3]],
        "end_effector_euler_xyz_rad": list(euler_xyz_rad(T_ee[:3, :3])),
        "tool_sensor_m": [float(v) for v in T_sensor[:3, 3]],
        "tool_tip_m": [float(v) for v in T_tip[:3, 3]],
        "tool_tip_R": [[float(v) for v in row] for row in T_tip[:3, :3]],
    }


def _fmt_vec(v: list[float]) -> str:
    return "  ".join(f"{x:+.4f}" for x in v)


def pose(
    joints: str = typer.Option(
        ..., "--joints", help="Six Kinova API joint angles in degrees: q1,q2,q3,q4,q5,q6."
    ),
    profile: str = typer.Option(DEFAULT_PROFILE, "--profile", "-p", help="Profile name or path."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Print the end-effector pose and the stick-tip position at the given joint angles."""
    q_deg = parse_floats(joints, 6, "--joints")
    if not all(math.isfinite(v) for v in q_deg):
        from hapex.errors import UserError

        raise UserError("--joints: every angle must be a finite number of degrees")
    prof = load_profile(profile)
    model = ArmModel.from_profile(prof)
    report = pose_report(model, np.radians(np.array(q_deg)))
    if as_json:
        print(json.dumps(report))
        return
    console = Console()
    console.print(f"profile [bold]{prof.name}[/bold]; arm base frame (x forward, y left, z up)")
    table = Table(show_header=True)
    table.add_column("frame")
    table.add_column("position x y z (m)")
    table.add_column("rotation R (rows)")
    for name, p_key, r_key in (
        ("end effector", "end_effector_m", "end_effector_R"),
        ("stick tip", "tool_tip_m", "tool_tip_R"),
    ):
        rows = report[r_key]
        assert isinstance(rows, list)
        p = report[p_key]
        assert isinstance(p, list)
        table.add_row(name, _fmt_vec(p), "\n".join(_fmt_vec(r) for r in rows))
    console.print(table)
    eul = report["end_effector_euler_xyz_rad"]
    assert isinstance(eul, list)
    console.print(
        "end effector orientation as the Kinova API reports it (Euler XYZ, R = Rx Ry Rz): "
        + "  ".join(f"{v:+.4f}" for v in eul)
        + " rad"
    )


def register(app: typer.Typer) -> None:
    app.command("pose")(pose)
