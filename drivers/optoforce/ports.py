"""One ``--port`` string names any OptoForce DAQ link.

- ``/dev/ttyACM0`` (any path): the USB/UART DAQ through pyserial;
- ``sim://optoforce?serial=ISE0A129&corrupt=0.01&seed=0``: an in-process DAQ emulator on a
  pseudo-terminal, opened through the same serial transport;
- ``can://INTERFACE/CHANNEL`` (``can://socketcan/can0``, ``can://virtual/test``): the CAN DAQ
  through python-can, optional ``?data_id=0x100&config_id=0x101``.
"""

from __future__ import annotations

from typing import Any
from urllib.parse import parse_qs, urlsplit

from drivers.errors import DeviceNotFound
from drivers.optoforce.can_transport import DEFAULT_CONFIG_ID, DEFAULT_DATA_ID, CanForceSensor
from drivers.optoforce.serial_transport import SerialForceSensor
from drivers.optoforce.stream import DaqStream


def sensor_for_port(port: str, **kwargs: Any) -> DaqStream:
    """The (unopened) sensor for ``port``; ``kwargs`` go to :class:`DaqStream`."""
    if not port:
        raise DeviceNotFound("no sensor port given (a device path, sim://..., or can://...)")
    if port.startswith("can://"):
        parts = urlsplit(port)
        channel = parts.path.lstrip("/")
        if not parts.netloc or not channel:
            raise DeviceNotFound(f"CAN port must be can://INTERFACE/CHANNEL, got {port!r}")
        opts = {k: v[-1] for k, v in parse_qs(parts.query).items()}
        unknown = set(opts) - {"data_id", "config_id"}
        if unknown:
            raise DeviceNotFound(f"unknown CAN port option(s): {', '.join(sorted(unknown))}")
        try:
            data_id = int(opts.get("data_id", str(DEFAULT_DATA_ID)), 0)
            config_id = int(opts.get("config_id", str(DEFAULT_CONFIG_ID)), 0)
            return CanForceSensor(
                channel=channel,
                interface=parts.netloc,
                data_id=data_id,
                config_id=config_id,
                **kwargs,
            )
        except ValueError as e:
            raise DeviceNotFound(f"bad CAN port {port!r}: {e}") from None
    return SerialForceSensor(port, **kwargs)
