"""The OptoForce DAQ over its USB (CDC-ACM) or UART serial link, through pyserial.

The port is opened exclusively (one process owns the DAQ), at 1,000,000 baud 8N1 without flow
control. Reading never blocks the event loop: the port's file descriptor is watched with
``loop.add_reader`` and whatever bytes are ready go straight to the frame decoder. A device that
vanishes (cable pulled) ends the stream with :class:`DeviceLost` instead of a hang.

``port`` is a device path (``/dev/ttyACM0``) or a simulator URL (``sim://optoforce?...``, see
:mod:`drivers.optoforce.emulator`): the URL starts an in-process emulator on a pseudo-terminal
and this same code opens that pty.
"""

from __future__ import annotations

import asyncio
import errno
import os
from typing import Any

import serial

from drivers.errors import DeviceBusy, DeviceLost, DeviceNotFound, DevicePermissionError
from drivers.optoforce.emulator import PtyEmulator, emulator_from_url, is_sim_url
from drivers.optoforce.stream import DaqStream

BAUD_RATE = 1_000_000


def open_serial_port(port: str) -> serial.Serial:
    """Open ``port`` exclusively, non-blocking; map failures to the drivers' errors."""
    ser = serial.Serial()
    ser.port = port
    ser.baudrate = BAUD_RATE
    ser.bytesize = serial.EIGHTBITS
    ser.parity = serial.PARITY_NONE
    ser.stopbits = serial.STOPBITS_ONE
    ser.xonxoff = False
    ser.rtscts = False
    ser.timeout = 0
    ser.write_timeout = 1.0
    ser.exclusive = True
    try:
        ser.open()
    except serial.SerialException as e:
        code = getattr(e, "errno", None)
        text = str(e)
        if code in (errno.ENOENT, errno.ENODEV, errno.ENXIO):
            raise DeviceNotFound(f"no serial device at {port} (is the DAQ plugged in?)") from None
        if code in (errno.EACCES, errno.EPERM):
            raise DevicePermissionError(
                f"permission denied on {port}: add yourself to the 'dialout' group "
                "(sudo usermod -aG dialout $USER, then log in again) or install a udev rule "
                "for USB id 04d8:000a"
            ) from None
        if code in (errno.EBUSY, errno.EAGAIN, errno.EWOULDBLOCK) or "exclusively lock" in text:
            raise DeviceBusy(f"{port} is in use by another process (close it and retry)") from None
        raise DeviceNotFound(f"cannot open {port}: {text}") from None
    return ser


class SerialForceSensor(DaqStream):
    """An OptoForce DAQ on a serial port (see :class:`DaqStream` for the sensor API)."""

    def __init__(self, port: str, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.port = port
        self.emulator: PtyEmulator | None = None
        self._serial: serial.Serial | None = None
        self._fd: int | None = None

    @property
    def port_name(self) -> str:
        return self.port

    async def _open_link(self) -> None:
        device = self.port
        if is_sim_url(self.port):
            try:
                self.emulator = emulator_from_url(self.port)
            except ValueError as e:
                raise DeviceNotFound(str(e)) from None
            device = self.emulator.start()
        try:
            self._serial = open_serial_port(device)
        except BaseException:
            self._stop_emulator()
            raise
        self._fd = self._serial.fileno()
        asyncio.get_running_loop().add_reader(self._fd, self._readable)

    def _readable(self) -> None:
        fd = self._fd
        if fd is None:
            return
        try:
            data = os.read(fd, 4096)
        except BlockingIOError:
            return
        except OSError as e:
            self._lost(f"{self.port}: device lost ({e.strerror})")
            return
        if not data:
            self._lost(f"{self.port}: device lost (end of stream: unplugged?)")
            return
        self._on_bytes(data)

    def _lost(self, message: str) -> None:
        self._unwatch()
        self._on_lost(DeviceLost(message))

    def _unwatch(self) -> None:
        if self._fd is not None:
            try:
                asyncio.get_running_loop().remove_reader(self._fd)
            except RuntimeError:
                pass
            self._fd = None

    def _write(self, data: bytes) -> None:
        self._raise_if_lost()
        if self._serial is None:
            raise DeviceLost(f"{self.port}: not open")
        try:
            self._serial.write(data)
        except (serial.SerialException, OSError) as e:
            self._lost(f"{self.port}: device lost while writing ({e})")
            self._raise_if_lost()

    async def _close_link(self) -> None:
        self._unwatch()
        if self._serial is not None:
            try:
                self._serial.close()
            except (serial.SerialException, OSError):
                pass
            self._serial = None
        self._stop_emulator()

    def _stop_emulator(self) -> None:
        if self.emulator is not None:
            self.emulator.stop()
            self.emulator = None
