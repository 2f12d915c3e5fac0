"""What a move is and what it reports: move kinds, blend extensions, outcomes, trajectory points."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from hapex.core.boundary import Boundary
from hapex.core.control import ControllerConfig, StopReason
from hapex.core.grid import Index
from hapex.runtime.contact import ContactEvent
from hapex.runtime.stop import StopEvent


class MoveKind(str, Enum):
    PROBE = "probe"  # into one unknown cell, at probe speed, contact armed
    TRANSIT = "transit"  # through known-free cells, at transit speed, contact armed
    RETRACT = "retract"  # back along the path just travelled, contact not re-armed
    JOG = "jog"


# Moves whose stopping point (not just the next step) is checked for collisions: those that
# head into space not known free at probe or jog speed, where a stop must not carry the stick
# into it. Transits and retracts run through known-free cells on lines checked before they
# start; at transit speed (0.2 m/s) their stopping distance (about 2 cm) would refuse every
# transit past an unknown cell the stick clears by less (seen on the 10x10x6 benchmark run).
STOPPING_POINT_CHECKED = frozenset({MoveKind.PROBE, MoveKind.JOG})

# Moves that settle on their target once the reference is at rest (to 0.1 mm on an arm with a
# joint estimate, for up to 0.1 s: hapex.runtime.motion.identified): a straight move whose end
# is the point asked for (a jog; the control benchmark's lines, which measure it). A transit or
# retract ends in known-free space, and a probe into an unknown cell (a move with a boundary:
# the explorer's) has swept its cell once its tip is at the centre; the next move plans from
# the measured tip, so these end as soon as the tip is within the executor's
# ``end_tolerance_m`` (else they settle too).
FINE_SETTLE_KINDS = frozenset({MoveKind.PROBE, MoveKind.JOG})

# A retract backs out along the line just travelled (or a line checked before it), and it is
# the only way out: when it stops, the run ends. A move stops once the task Jacobian's smallest
# singular value falls below the controller's limit, and braking carries the arm a little past
# that point (measured: a real-clock transit stopped at 0.0200, its retract at 0.0198 in its
# first step, and the run ended on it). So a retract that starts below the limit runs with the
# limit lowered to RETRACT_SIGMA_KEEP of where it starts: heading back the way it came, the
# value rises; if it falls further, the retract stops as any move does. Never below
# RETRACT_SIGMA_FLOOR of the limit: there the arm is at the singularity, not near it (the
# damping, from ``damping_onset``, bounds the joint speeds on the way; the tracking check
# still watches the tip).
RETRACT_SIGMA_KEEP = 0.9
RETRACT_SIGMA_FLOOR = 0.25


def retract_controller(controller: ControllerConfig, sigma_start: float) -> ControllerConfig | None:
    """The settings a retract that starts at the singular value ``sigma_start``, below the
    limit, runs with; None where it is at the singularity itself (below the floor)."""
    floor = RETRACT_SIGMA_FLOOR * controller.singular_value_min
    limit = RETRACT_SIGMA_KEEP * sigma_start
    if limit < floor:
        return None
    return dataclasses.replace(
        controller, singular_value_min=min(limit, controller.singular_value_min)
    )


@dataclass(frozen=True)
class Extension:
    """A further collinear target handed to a running move (blend, no stop)."""

    target_m: np.ndarray
    open_cells: frozenset[Index]
    boundary: Boundary | None = None  # the unknown cell it heads into (speed profile)


ExtendFn = Callable[[np.ndarray], Extension | None]
PassedFn = Callable[[np.ndarray], None]


@dataclass
class MoveOutcome:
    kind: MoveKind
    reached: bool
    start_m: np.ndarray
    end_m: np.ndarray
    target_m: np.ndarray
    stop: StopEvent | None = None
    contact: ContactEvent | None = None
    contact_tip_m: np.ndarray | None = None
    contact_q_rad: np.ndarray | None = None  # the joints when the contact was read (joint moves)
    # A joint move's path: per control step, the joints and whether the stick read free then
    # (the force under half of both contact thresholds): where a touch may be placed
    # (hapex.core.joint_touch_place).
    joint_path: list[tuple[np.ndarray, bool]] = field(default_factory=list)
    overtravel_m: float = 0.0
    max_error_m: float = 0.0
    final_error_m: float = 0.0
    duration_s: float = 0.0
    path_length_m: float = 0.0
    steps: int = 0
    min_speed_scale: float = 1.0
    passed_m: list[np.ndarray] = field(default_factory=list)
    # Speed profile: the planned cap in each boundary cell and the measured tip speed as the
    # stick crossed into it (one per boundary crossed), the measured speed at the contact.
    boundary_caps_mps: list[float] = field(default_factory=list)
    boundary_speeds_mps: list[float] = field(default_factory=list)
    contact_speed_mps: float | None = None
    stopped_s: float | None = None  # when the joints last changed after a stop (arm at rest)

    @property
    def reason(self) -> StopReason | None:
        return self.stop.reason if self.stop else None


@dataclass(frozen=True)
class TrajectoryPoint:
    t_s: float
    q_rad: tuple[float, ...]
    tip_m: tuple[float, float, float]
    ref_m: tuple[float, float, float]
