"""Kinova over CAN: refused, because no public protocol exists. And the transport seam.

**Why this backend refuses.** The JACO2 base has CAN hardware (the SDK's KinovaTypes.h names an
internal and an external CAN port), but Kinova publishes no CAN protocol for Gen2 arms or their
actuators. The actuators themselves sit on an internal RS-485 bus, reachable only through the
SDK's RS-485 tunnel, which disables the normal API until the arm is rebooted. A CAN backend
cannot be written from public facts, so :class:`KinovaCanArm` refuses with
:class:`~drivers.errors.NotSupported` instead of pretending. (Gen3 arms use Ethernet and
protobuf, Kortex: a different arm.)

**The transport seam: how to add a backend.** Every arm transport is one module with one class
implementing ``drivers.kinova.arm.Arm``, registered by name in ``drivers.kinova.registry``.
Nothing above the drivers knows the transport. The contract, in SI units (radians, seconds):

- ``connect()``: open the link, find the arm (by serial number when one is named); raise
  ``DeviceNotFound`` / ``DevicePermissionError`` / ``DeviceBusy`` with a message saying what to
  do. ``close()``: stop and release everything; safe to call twice.
- ``start()``: take control for joint-velocity streaming, at zero velocity.
- ``send_joint_velocity_point(qd_rad_s)``: queue exactly one point of 6 joint velocities for
  one 10 ms firmware cycle. The caller paces it (``drivers.kinova.pacer.VelocityPacer`` driven
  by the runtime or by ``drivers.kinova.pacing.PacingThread``); the arm must stop when points
  stop arriving.
- ``read_joint_positions_rad()``: the 6 measured angles in the Kinova API convention
  (= URDF joint values), continuous joints unwrapped as the arm reports them.
- ``stop()``: zero velocity, drop anything queued, release control. ``home()``: start the
  firmware's move home and return at once.
- Raise ``DeviceLost`` when the link drops mid-run, ``ProtocolError`` for answers the protocol
  does not allow. A byte-level protocol goes in its own pure module (frames, checksums) apart
  from the transport that moves the bytes, so tests feed it bytes directly.

A real Kinova CAN backend would therefore be one new module (say ``drivers/kinova/can_gen2.py``)
with its protocol module beside it, plus one line in the registry.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NoReturn

from drivers.errors import NotSupported
from drivers.kinova.arm import Arm

REFUSAL = (
    "Kinova publishes no CAN protocol for Gen2 arms; a CAN backend cannot be written from "
    'public facts. Use the USB backend (arm = "kinova-usb")'
)


class KinovaCanArm(Arm):
    """Refuses at construction (and on every method, should a subclass get past that)."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        raise NotSupported(REFUSAL)

    def _refuse(self) -> NoReturn:
        raise NotSupported(REFUSAL)

    def connect(self) -> None:
        self._refuse()

    def close(self) -> None:
        self._refuse()

    def start(self) -> None:
        self._refuse()

    def stop(self) -> None:
        self._refuse()

    def home(self) -> None:
        self._refuse()

    def read_joint_positions_rad(self) -> tuple[float, ...]:
        self._refuse()

    def send_joint_velocity_point(self, qd_rad_s: Sequence[float]) -> None:
        self._refuse()
