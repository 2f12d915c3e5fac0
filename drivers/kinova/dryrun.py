"""``--dry-run`` enforced in the driver: an arm wrapper that reads but never moves.

Connecting and reading joint positions pass through to the real backend (so a dry run shows
what would happen from where the arm really is); taking control, homing and every velocity
point are refused here and counted, so nothing that moves the arm ever reaches the device.
"""

from __future__ import annotations

from collections.abc import Sequence

from drivers.kinova.arm import Arm


class DryRunArm(Arm):
    def __init__(self, inner: Arm) -> None:
        self.inner = inner
        self.limits = inner.limits
        self.withheld: list[str] = []

    def connect(self) -> None:
        self.inner.connect()

    def close(self) -> None:
        self.inner.close()

    def start(self) -> None:
        self.withheld.append("start")

    def stop(self) -> None:
        self.withheld.append("stop")

    def home(self) -> None:
        self.withheld.append("home")

    def halt(self) -> None:
        self.withheld.append("halt")

    def erase_queue(self) -> None:
        self.withheld.append("erase_queue")

    def read_joint_positions_rad(self) -> tuple[float, ...]:
        return self.inner.read_joint_positions_rad()

    def send_joint_velocity_point(self, qd_rad_s: Sequence[float]) -> None:
        self.withheld.append("send_joint_velocity_point")
