"""A commented profile written from a base profile's values: what ``hapex profile new`` writes.

Every field of every section is written (so the file shows everything a user may set), each with
a comment saying what it is, its unit and, for the tool, how to measure it. Loading the file back
gives the base profile's values exactly, under the new name.
"""

from __future__ import annotations

import json
from dataclasses import fields
from enum import Enum
from typing import Any

from hapex.config import _SECTIONS, Profile

HEADER = """\
# hapex profile {name!r}: written by `hapex profile new` from profile {base!r}.
#
# Every value is checked when the profile is loaded, before anything connects or moves: against
# the JACO2's limits (Cartesian speed 0.20 m/s, acceleration 0.64 m/s^2, one velocity point per
# 10 ms, the URDF's joint limits), the sensor's range, and the grid's reach. A bad value is one
# line naming the section, the key and the limit. Check this file with
#     hapex profile check {path}
# then the machine with
#     hapex doctor --profile {path}
"""

SECTION_DOCS: dict[str, str] = {
    "drivers": "Which arm and sensor drivers; the real rig is kinova-usb + optoforce-serial.",
    "arm": "The arm model and its reference poses (Kinova API angles, degrees).",
    "tool": (
        "The sensing tool, measured along the end-effector z axis (out of the hand) from the\n"
        "end-effector origin, 0.16 m beyond the last wrist actuator (the JACO2's D6).\n"
        "Measure with the tool mounted as it will be used: a ruler along the stick, outwards."
    ),
    "grid": (
        "Where the grid of cubes sits in the arm base frame (x forward, y left, z up, metres).\n"
        "Width runs along y (centred on center_y_m), height along z, depth along x."
    ),
    "motion": "Speeds and the controller (the JACO2 limits apply; see the header).",
    "contact": "When a force counts as a touch, and how old a sample may be.",
    "sensor": "The DAQ's sample rate and low-pass, and the simulated sensor's noise model.",
    "body": "The mobile robot's body as a box in the arm base frame; nothing may enter it.",
}

KEY_DOCS: dict[tuple[str, str], str] = {
    ("drivers", "arm"): '"mock" (simulated) or "kinova-usb" (the Gen2 USB SDK)',
    ("drivers", "sensor"): '"sim", "optoforce-serial" (USB DAQ) or "optoforce-can"',
    ("drivers", "sensor_port"): "the DAQ's tty, e.g. /dev/ttyACM0 (hapex doctor lists them)",
    ("drivers", "can_channel"): "CAN DAQ only: the socketcan channel",
    ("drivers", "can_interface"): "CAN DAQ only: the python-can interface",
    ("drivers", "arm_serial"): "set it when several arms are on USB (hapex doctor lists them)",
    ("drivers", "calibration"): "the file hapex calibrate-sensor wrote (empty: tare at rest)",
    ("drivers", "sensitivity_report"): (
        "the sensor's sensitivity report (counts per N per axis; empty: OMD-20-SE-40N nominal),"
        " e.g. OMD-20-SE-40N.toml or the file shipped with the unit"
    ),
    ("drivers", "mock_dynamics"): 'mock arm only: "ideal" or "calibrated" actuator dynamics',
    ("arm", "urdf"): "arm model, relative to profiles/ or absolute",
    ("arm", "home_deg"): "the factory home pose, 6 joint angles in degrees",
    ("arm", "ready_deg"): (
        "the stick tip inside the grid at the exploring orientation (seeds the IK of every cell;"
        " `hapex profile check` suggests one when it is not)"
    ),
    ("arm", "link_margin_m"): "added around every link's collision capsule, metres",
    ("tool", "handle_length_m"): "length of the handle the gripper holds, metres",
    ("tool", "handle_radius_m"): "its radius (not diameter), metres",
    ("tool", "sensor_offset_m"): "from the end-effector origin to the sensor's centre, metres",
    ("tool", "sensor_length_m"): "the sensor's length along the tool axis, metres",
    ("tool", "sensor_radius_m"): "the sensor's radius, metres",
    ("tool", "stick_length_m"): "from the sensor to the stick's tip, metres",
    ("tool", "stick_radius_m"): "the stick's radius, metres",
    ("tool", "stick_mass_kg"): "the stick's mass (its weight is calibrated out), kilograms",
    ("tool", "pitch_deg"): "exploring orientation: > 0 tips the stick down, degrees",
    ("tool", "yaw_deg"): "> 0 turns the stick left, degrees",
    ("tool", "roll_deg"): "turns the tool about the stick, degrees",
    ("tool", "extra_orientations_deg"): (
        "further passes, one per [pitch_deg, yaw_deg, roll_deg], over the cells the passes "
        "before left in the stick's shadow"
    ),
    ("grid", "cell_size_m"): "the side of one cube, metres",
    ("grid", "first_layer_x_m"): "the grid's near face, metres ahead of the arm base",
    ("grid", "bottom_z_m"): "the grid's bottom face, metres above (> 0) or below the base",
    ("grid", "center_y_m"): "the grid's centre across its width, metres (> 0: left)",
    ("grid", "shape"): "[width, height, depth] in cells (--grid WxHxD overrides it)",
    ("grid", "above_known_free"): (
        "true: the space over the grid is known free (top-row cells probed from above)"
    ),
    ("motion", "probe_speed_mps"): "speed into unknown cells, m/s (at most 0.20)",
    ("motion", "transit_speed_mps"): "speed through known-free space, m/s (at most 0.20)",
    ("motion", "slow_near_unknown"): (
        "true: a transit or retract slows to the probe's entry speed where the stick passes"
        " within half a cell of a cell not known free (a real obstacle's sliver may reach that"
        " far into a cell held free)"
    ),
    ("motion", "max_accel_mps2"): "Cartesian acceleration, m/s^2 (at most 0.64)",
    ("motion", "max_jerk_mps3"): "Cartesian jerk, m/s^3",
    ("motion", "control_period_s"): "the control loop's period: a whole number of 10 ms",
    ("motion", "stream_period_s"): "one velocity point per 10 ms: the JACO2's rule, keep 0.01",
    ("motion", "position_gain_per_s"): "P correction of the tip's position error, 1/s",
    ("motion", "orientation_gain_per_s"): "P correction of its orientation error, 1/s",
    ("motion", "max_tracking_error_m"): "a larger error from the reference stops the arm, metres",
    ("motion", "singular_value_min"): "a smaller Jacobian singular value stops the arm",
    ("motion", "goal_tolerance_m"): "a move ends within this distance of its goal, metres",
    ("contact", "lateral_threshold_n"): "a touch: lateral force over this, newtons (thesis: 2)",
    ("contact", "axial_threshold_n"): "or axial force over this, newtons (thesis: 4)",
    ("contact", "retract_limit_n"): "a snag while backing out: force magnitude over this, N",
    ("contact", "stale_after_s"): "an older newest sample stops the arm, seconds",
    ("sensor", "rate_hz"): "DAQ sample rate: 1000, 333.333, 100, 30 or 10 Hz",
    ("sensor", "filter_hz"): "DAQ low-pass cut-off: 0 (none), 500, 150, 50, 15, 5 or 1.5 Hz",
    ("sensor", "noise_n"): "simulated sensor only: white noise, newtons rms",
    ("sensor", "vibration_n"): "simulated sensor only: stick vibration amplitude, newtons",
    ("sensor", "contact_stiffness_n_per_m"): "simulated world only: contact spring, N/m",
    ("body", "min_m"): "the body box's lowest corner [x, y, z], metres",
    ("body", "max_m"): "its highest corner [x, y, z], metres",
}


def toml_value(value: Any) -> str:
    """``value`` as TOML: enums by value, tuples as arrays, floats round-tripping exactly."""
    if isinstance(value, Enum):
        value = value.value
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML")


def _comment(text: str, indent: str = "") -> list[str]:
    return [f"{indent}# {line}".rstrip() for line in text.splitlines()]


def render_profile(base: Profile, name: str, path_hint: str) -> str:
    """The commented TOML text of ``base``'s values under the name ``name``."""
    lines = HEADER.format(name=name, base=base.name, path=path_hint).splitlines()
    lines += [
        f"name = {toml_value(name)}",
        f"description = {toml_value(f'{name}: from {base.name}')}",
        "# a world from profiles/worlds/ (simulated rig only)",
        f"world = {toml_value(base.world)}",
    ]
    for section, cls in _SECTIONS.items():
        values = getattr(base, section)
        lines += ["", *_comment(SECTION_DOCS.get(section, "")), f"[{section}]"]
        for f in fields(cls):
            doc = KEY_DOCS.get((section, f.name), "")
            text = f"{f.name} = {toml_value(getattr(values, f.name))}"
            lines.append(f"{text}  # {doc}" if doc and len(text) + len(doc) < 96 else text)
            if doc and len(text) + len(doc) >= 96:
                lines[-1:] = [*_comment(doc), text]
    return "\n".join(lines) + "\n"
