"""The OptoForce DAQ over CAN, through python-can, feeding the same byte-stream decoder.

The CAN DAQ carries the serial protocol's bytes in CAN frames: the host's configuration goes
out as an 8-byte frame then a 1-byte frame on the config id (default 0x101); the DAQ's frames
arrive split over consecutive 8-byte frames on the data id (default 0x100). Concatenating the
data payloads restores the byte stream, so the decoder (with its checksum and resync) is the
one the serial transport uses. A reader thread blocks in ``bus.recv`` and hands every data
payload to the event loop thread; a failing bus ends the stream with DeviceLost.
"""

from __future__ import annotations

import asyncio
import threading
from typing import Any

import can

from drivers.errors import DeviceLost, DeviceNotFound, DevicePermissionError
from drivers.optoforce.stream import DaqStream

DEFAULT_DATA_ID = 0x100
DEFAULT_CONFIG_ID = 0x101
CAN_PAYLOAD_MAX = 8


def split_for_can(data: bytes) -> list[bytes]:
    """Consecutive payloads of at most 8 bytes (a 9-byte config: 8 + 1)."""
    return [data[i : i + CAN_PAYLOAD_MAX] for i in range(0, len(data), CAN_PAYLOAD_MAX)]


def open_can_bus(interface: str, channel: str, **kwargs: Any) -> can.BusABC:
    """Open a python-can bus; map failures to the drivers' errors."""
    try:
        return can.Bus(interface=interface, channel=channel, **kwargs)
    except can.CanInterfaceNotImplementedError as e:
        raise DeviceNotFound(f"CAN interface {interface!r} is not available: {e}") from None
    except PermissionError as e:
        raise DevicePermissionError(f"CAN {interface}/{channel}: permission denied ({e})") from None
    except (can.CanInitializationError, can.CanOperationError, OSError, ValueError) as e:
        raise DeviceNotFound(f"cannot open CAN {interface}/{channel}: {e}") from None


class _Receiver:
    """Reads the bus in its own thread; hands data payloads to the event loop thread."""

    def __init__(self, owner: CanForceSensor, bus: can.BusABC, loop: asyncio.AbstractEventLoop):
        self.owner = owner
        self.bus = bus
        self.loop = loop
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="optoforce-can-rx", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        data_id = self.owner.data_id
        while not self._stop.is_set():
            try:
                msg = self.bus.recv(timeout=0.05)
            except Exception as e:  # the adapter went away: report once and end
                if not self._stop.is_set():
                    lost = DeviceLost(f"{self.owner.port_name}: CAN bus lost ({e})")
                    self._post(self.owner._on_lost, lost)
                return
            if msg is not None and msg.arbitration_id == data_id and not msg.is_error_frame:
                self._post(self.owner._on_bytes, bytes(msg.data))

    def _post(self, fn, arg) -> None:  # type: ignore[no-untyped-def]
        try:
            self.loop.call_soon_threadsafe(fn, arg)
        except RuntimeError:  # loop closed
            self._stop.set()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)


class CanForceSensor(DaqStream):
    """An OptoForce DAQ on a CAN bus (see :class:`DaqStream` for the sensor API)."""

    def __init__(
        self,
        channel: str = "can0",
        interface: str = "socketcan",
        data_id: int = DEFAULT_DATA_ID,
        config_id: int = DEFAULT_CONFIG_ID,
        bus_kwargs: dict[str, Any] | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(**kwargs)
        for name, v in (("data_id", data_id), ("config_id", config_id)):
            if not 0 <= v <= 0x7FF:
                raise ValueError(f"{name} must be an 11-bit CAN id, got {v:#x}")
        self.channel = channel
        self.interface = interface
        self.data_id = data_id
        self.config_id = config_id
        self.bus_kwargs = bus_kwargs or {}
        self._bus: can.BusABC | None = None
        self._receiver: _Receiver | None = None

    @property
    def port_name(self) -> str:
        return f"CAN {self.interface}/{self.channel}"

    async def _open_link(self) -> None:
        self._bus = open_can_bus(self.interface, self.channel, **self.bus_kwargs)
        self._receiver = _Receiver(self, self._bus, asyncio.get_running_loop())

    def _write(self, data: bytes) -> None:
        self._raise_if_lost()
        if self._bus is None:
            raise DeviceLost(f"{self.port_name}: not open")
        try:
            for chunk in split_for_can(data):
                self._bus.send(
                    can.Message(arbitration_id=self.config_id, data=chunk, is_extended_id=False)
                )
        except (can.CanError, OSError) as e:
            self._on_lost(DeviceLost(f"{self.port_name}: send failed ({e})"))
            self._raise_if_lost()

    async def _close_link(self) -> None:
        if self._receiver is not None:
            self._receiver.stop()
            self._receiver = None
        if self._bus is not None:
            self._bus.shutdown()
            self._bus = None
