"""The arm interface every Kinova backend implements, and the JACO2 firmware limits.

Units are SI (radians, seconds); degrees exist only inside the USB SDK backend. Joint values are
the Kinova API angles (in radians), which are also the URDF joint values (no offsets).
Continuous joints report unwrapped angles (the API reports e.g. 440.8 deg): compare modulo 2 pi.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from types import TracebackType

DOF = 6


def _deg(values: Sequence[float]) -> tuple[float, ...]:
    return tuple(math.radians(v) for v in values)


@dataclass(frozen=True)
class ArmLimits:
    """Firmware-side limits of the arm, per joint.

    ``lower_rad``/``upper_rad`` are ``None`` for continuous joints.
    """

    speed_rad_s: tuple[float, ...]
    accel_rad_s2: tuple[float, ...]
    lower_rad: tuple[float | None, ...]
    upper_rad: tuple[float | None, ...]
    encoder_resolution_rad: tuple[float, ...]
    cycle_period_s: float = 0.01
    queue_depth: int = 2000

    def is_continuous(self, joint: int) -> bool:
        return self.lower_rad[joint] is None


# hardware.md: 36 deg/s (joints 1-3), 48 deg/s (4-6); firmware acceleration ~200 deg/s^2;
# joint 2 within 47..313 deg, joint 3 within 19..341 deg, the others continuous; encoders
# resolve 0.047 to 0.068 deg (thesis 6.3.1): the coarse value for the big actuators.
JACO2_LIMITS = ArmLimits(
    speed_rad_s=_deg([36.0, 36.0, 36.0, 48.0, 48.0, 48.0]),
    accel_rad_s2=_deg([200.0] * DOF),
    lower_rad=(None, math.radians(47.0), math.radians(19.0), None, None, None),
    upper_rad=(None, math.radians(313.0), math.radians(341.0), None, None, None),
    encoder_resolution_rad=_deg([0.068, 0.068, 0.068, 0.047, 0.047, 0.047]),
)

# Factory home angles of the JACO2 (kinova-ros), degrees in the Kinova API convention.
JACO2_HOME_RAD = _deg([275.3, 167.6, 57.4, 240.8, 82.8, 75.8])


class Arm(ABC):
    """A 6-joint arm driven by a stream of joint-velocity points.

    The firmware consumes one point per ``limits.cycle_period_s`` (10 ms) from a queue and
    sets zero velocity in a cycle with no point: the caller must send exactly one point per
    cycle (see ``drivers.kinova.pacer``). The default state is zero velocity.
    """

    limits: ArmLimits = JACO2_LIMITS

    @abstractmethod
    def connect(self) -> None:
        """Open the link to the arm (load the SDK, pick the device)."""

    @abstractmethod
    def close(self) -> None:
        """Stop and release everything; safe to call twice."""

    @abstractmethod
    def start(self) -> None:
        """Take control for joint-velocity streaming, with zero velocity."""

    @abstractmethod
    def stop(self) -> None:
        """Zero velocity, erase the queued points, release control."""

    @abstractmethod
    def home(self) -> None:
        """Start the firmware's move to the home position (returns at once)."""

    @abstractmethod
    def read_joint_positions_rad(self) -> tuple[float, ...]:
        """The measured joint angles (API convention, radians, unwrapped)."""

    @abstractmethod
    def send_joint_velocity_point(self, qd_rad_s: Sequence[float]) -> None:
        """Queue exactly one joint-velocity point (one 10 ms firmware cycle)."""

    def halt(self) -> None:
        """Stop now: drop any queued points and command zero velocity, keeping control.

        Backends override this with their fastest stop (the USB SDK erases the trajectory
        queue first); the default sends one zero point.
        """
        self.send_joint_velocity_point((0.0,) * DOF)

    def erase_queue(self) -> None:
        """Drop the queued points without adding one (a controlled stop sends its own ramp
        next). Backends without a queue erase fall back to :meth:`halt`, the immediate stop."""
        self.halt()

    def __enter__(self) -> Arm:
        self.connect()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
