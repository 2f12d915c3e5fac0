"""The arm URDF as hapex uses it: the file on disk rewritten from the profile's tool and body.

``profiles/j2n6s300.urdf`` holds the JACO2 with the sensing tool and the robot body at their
default sizes. :func:`profile_urdf_xml` rewrites the tool links (handle, sensor, stick, tip) and
the body box from the profile's ``[tool]`` and ``[body]`` sections, so one URDF serves every
tool and every robot. :func:`pinocchio_xml` then turns the continuous joints into revolute joints
with wide limits so Pinocchio uses one angle per joint (``nq = 6``) rather than (cos, sin);
the continuity of those joints is kept by :class:`hapex.core.kinematics.ArmModel`.

:func:`collision_cylinders` reads every link's collision cylinder (in its link frame), which the
kinematics turns into capsules. Pure functions: text in, text or data out (the file is read by
:func:`read_urdf`, the only I/O here).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hapex.config import BodyConfig, ToolConfig
from hapex.errors import ConfigError

# Joint limits handed to Pinocchio for continuous joints (radians): wide enough never to bind.
_CONTINUOUS_LIMIT_RAD = 1.0e3


@dataclass(frozen=True)
class Cylinder:
    """A collision cylinder of one link: axis along the z of ``T_link_cyl``, centred on it.

    ``T_link_cyl`` is the 4x4 pose of the cylinder in its link frame; metres.
    """

    link: str
    radius_m: float
    length_m: float
    T_link_cyl: np.ndarray

    def endpoints_link_m(self) -> tuple[np.ndarray, np.ndarray]:
        """The two ends of the cylinder's axis, in the link frame."""
        half = self.length_m / 2.0
        R, p = self.T_link_cyl[:3, :3], self.T_link_cyl[:3, 3]
        return p - half * R[:, 2], p + half * R[:, 2]


def read_urdf(path: Path) -> str:
    """The URDF text at ``path``; a missing or unreadable file is a :class:`ConfigError`."""
    try:
        return path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"cannot read arm model {path}: {e}") from None


def _parse(xml: str) -> ET.Element:
    try:
        return ET.fromstring(xml)
    except ET.ParseError as e:
        raise ConfigError(f"arm model is not valid XML: {e}") from None


def _find(root: ET.Element, tag: str, name: str) -> ET.Element:
    el = root.find(f"{tag}[@name='{name}']")
    if el is None:
        raise ConfigError(f"arm model has no {tag} named {name!r}")
    return el


def _fmt(*values: float) -> str:
    return " ".join(f"{v:.9g}" for v in values)


def _set_cylinder(
    root: ET.Element, link: str, z_center_m: float, radius_m: float, length_m: float
) -> None:
    col = _find(root, "link", link).find("collision")
    if col is None:
        raise ConfigError(f"arm model link {link!r} has no collision element")
    origin, cyl = col.find("origin"), col.find("geometry/cylinder")
    if origin is None or cyl is None:
        raise ConfigError(f"arm model link {link!r} needs a collision origin and cylinder")
    origin.set("xyz", _fmt(0.0, 0.0, z_center_m))
    origin.set("rpy", "0 0 0")
    cyl.set("radius", _fmt(radius_m))
    cyl.set("length", _fmt(length_m))


def _set_joint_z(root: ET.Element, joint: str, z_m: float) -> None:
    origin = _find(root, "joint", joint).find("origin")
    if origin is None:
        raise ConfigError(f"arm model joint {joint!r} has no origin")
    origin.set("xyz", _fmt(0.0, 0.0, z_m))
    origin.set("rpy", "0 0 0")


def profile_urdf_xml(xml: str, tool: ToolConfig, body: BodyConfig) -> str:
    """The URDF with the tool links and the body box rewritten from ``tool`` and ``body``."""
    root = _parse(xml)
    handle_center = tool.sensor_offset_m - tool.handle_length_m / 2.0
    _set_cylinder(root, "tool_handle", handle_center, tool.handle_radius_m, tool.handle_length_m)
    _set_joint_z(root, "tool_handle_joint", 0.0)
    _set_joint_z(root, "tool_sensor_joint", tool.sensor_offset_m)
    _set_cylinder(root, "tool_sensor", 0.0, tool.sensor_radius_m, tool.sensor_length_m)
    _set_joint_z(root, "tool_stick_joint", 0.0)
    _set_cylinder(
        root, "tool_stick", tool.stick_length_m / 2.0, tool.stick_radius_m, tool.stick_length_m
    )
    _set_joint_z(root, "tool_tip_joint", tool.stick_length_m)

    col = _find(root, "link", "robot_body").find("collision")
    origin = None if col is None else col.find("origin")
    box = None if col is None else col.find("geometry/box")
    if origin is None or box is None:
        raise ConfigError("arm model link 'robot_body' needs a collision origin and box")
    lo, hi = np.asarray(body.min_m), np.asarray(body.max_m)
    origin.set("xyz", _fmt(*((lo + hi) / 2.0)))
    origin.set("rpy", "0 0 0")
    box.set("size", _fmt(*(hi - lo)))
    return ET.tostring(root, encoding="unicode")


def continuous_joints(xml: str) -> tuple[str, ...]:
    """Names of the continuous joints, in file order."""
    root = _parse(xml)
    return tuple(j.get("name", "") for j in root.iter("joint") if j.get("type") == "continuous")


def pinocchio_xml(xml: str) -> str:
    """The URDF with each continuous joint made revolute with limits that never bind."""
    root = _parse(xml)
    for joint in root.iter("joint"):
        if joint.get("type") != "continuous":
            continue
        joint.set("type", "revolute")
        limit = joint.find("limit")
        if limit is None:
            limit = ET.SubElement(joint, "limit", {"effort": "0", "velocity": "0"})
        limit.set("lower", _fmt(-_CONTINUOUS_LIMIT_RAD))
        limit.set("upper", _fmt(_CONTINUOUS_LIMIT_RAD))
    return ET.tostring(root, encoding="unicode")


def _rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def _floats(text: str | None, n: int, where: str) -> list[float]:
    try:
        values = [float(v) for v in (text or " ".join(["0"] * n)).split()]
    except ValueError:
        raise ConfigError(f"arm model: bad numbers {text!r} in {where}") from None
    if len(values) != n:
        raise ConfigError(f"arm model: expected {n} numbers in {where}, got {text!r}")
    return values


def collision_cylinders(xml: str) -> tuple[Cylinder, ...]:
    """Every cylinder collision element, with its pose in its link frame (links in file order)."""
    root = _parse(xml)
    out: list[Cylinder] = []
    for link in root.iter("link"):
        name = link.get("name", "")
        for col in link.findall("collision"):
            cyl = col.find("geometry/cylinder")
            if cyl is None:
                continue
            origin = col.find("origin")
            xyz = _floats(None if origin is None else origin.get("xyz"), 3, f"{name} origin")
            rpy = _floats(None if origin is None else origin.get("rpy"), 3, f"{name} origin")
            T = np.eye(4)
            T[:3, :3] = _rpy_matrix(*rpy)
            T[:3, 3] = xyz
            radius = _floats(cyl.get("radius"), 1, f"{name} cylinder radius")[0]
            length = _floats(cyl.get("length"), 1, f"{name} cylinder length")[0]
            out.append(Cylinder(link=name, radius_m=radius, length_m=length, T_link_cyl=T))
    return tuple(out)
