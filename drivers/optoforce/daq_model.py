"""What an OptoForce DAQ does with the host's bytes and what it sends back (pure, no I/O).

Shared by the pseudo-terminal emulator and the CAN emulator: parses configuration frames and
serial-number requests, answers them, applies the edge-triggered tare, and builds the data
frames of a deterministic test signal (a function of the sample counter, so a test can check
every sample it received against what the DAQ sent).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from drivers.optoforce.protocol import (
    HOST_SYNC,
    SYNC,
    Filter,
    FrameKind,
    Speed,
    Zero,
    checksum,
    encode_config_ack,
    encode_data_frame,
    encode_serial_reply,
    serial_number_request,
)
from drivers.optoforce.status import Fault, encode_status

CountsSignal = Callable[[int], tuple[int, ...]]
_SERIAL_REQUEST = serial_number_request()


def default_signal(counter: int) -> tuple[int, int, int]:
    """A deterministic 3-axis test signal in counts (a few newtons on an OMD-20-SE-40N)."""
    return (
        round(600 * math.sin(counter * 0.05)),
        round(450 * math.cos(counter * 0.031)),
        round(-1200 + 300 * math.sin(counter * 0.017)),
    )


@dataclass(frozen=True, slots=True)
class DaqConfig:
    speed: Speed
    filter: Filter
    zero: Zero


class DaqModel:
    """The DAQ's state machine. ``handle_host(bytes)`` returns the replies to send."""

    def __init__(
        self,
        serial: str = "ISE0A129",
        kind: FrameKind = FrameKind.DATA_1CH_3AXIS,
        speed: Speed = Speed.HZ_100,
        filter: Filter = Filter.HZ_15,
        signal: CountsSignal | None = None,
        counter_start: int = 0,
        counter_step_is_divisor: bool = False,
        status: int = 0,
        answers_serial_request: bool = True,
    ) -> None:
        encode_serial_reply(serial)  # validates
        self.serial = serial
        self.kind = kind
        self.config = DaqConfig(speed, filter, Zero.REMOVE)
        self.signal: CountsSignal = signal or default_signal
        self.counter = counter_start % 65536
        self.counter_step_is_divisor = counter_step_is_divisor
        self.status = status
        self.answers_serial_request = answers_serial_request
        self.tare_counts: tuple[int, ...] | None = None
        self.configs_received = 0
        self._host = bytearray()

    @property
    def period_s(self) -> float:
        return self.config.speed.period_s

    @property
    def streaming(self) -> bool:
        return self.config.speed is not Speed.STOP

    def set_faults(self, faults: Fault, faulty_sensor: int = 0) -> None:
        """Report ``faults`` in the status word of every following frame."""
        self.status = encode_status(faults, faulty_sensor)

    def raw_counts(self, counter: int) -> tuple[int, ...]:
        c = tuple(self.signal(counter))
        if self.kind is FrameKind.DATA_1CH_3AXIS:
            return c[:3]
        if self.kind is FrameKind.DATA_1CH_6AXIS:
            return (c + (0, 0, 0))[:6]
        return c[:3] * 4

    def expected_counts(self, counter: int) -> tuple[int, ...]:
        """The counts the DAQ reports for ``counter`` under the current tare."""
        raw = self.raw_counts(counter)
        if self.tare_counts is None:
            return raw
        return tuple(r - t for r, t in zip(raw, self.tare_counts))

    def next_frame(self) -> bytes:
        """The next data frame; advances the counter."""
        frame = encode_data_frame(
            self.counter, self.status, self.expected_counts(self.counter), self.kind
        )
        step = self.config.speed.value if self.counter_step_is_divisor else 1
        self.counter = (self.counter + max(1, step)) % 65536
        return frame

    def handle_host(self, data: bytes) -> list[bytes]:
        """Parse host bytes; return the replies (acknowledges, serial number)."""
        self._host.extend(data)
        replies: list[bytes] = []
        buf = self._host
        while buf:
            if buf[0] == SYNC:
                if len(buf) < 9:
                    if bytes(buf[:4]) != bytes((SYNC, 0, 50, 3))[: len(buf)]:
                        del buf[0]
                        continue
                    break
                frame = bytes(buf[:9])
                if frame[:4] == bytes((SYNC, 0, 50, 3)) and checksum(frame[:7]) == int.from_bytes(
                    frame[7:], "big"
                ):
                    replies.append(self._apply_config(frame[4], frame[5], frame[6]))
                    del buf[:9]
                else:
                    del buf[0]
            elif buf[0] == HOST_SYNC:
                n = len(_SERIAL_REQUEST)
                if len(buf) < n:
                    if bytes(buf) != _SERIAL_REQUEST[: len(buf)]:
                        del buf[0]
                        continue
                    break
                if bytes(buf[:n]) == _SERIAL_REQUEST:
                    if self.answers_serial_request:
                        replies.append(encode_serial_reply(self.serial))
                    del buf[:n]
                else:
                    del buf[0]
            else:
                del buf[0]
        return replies

    def _apply_config(self, speed: int, filt: int, zero: int) -> bytes:
        try:
            new = DaqConfig(Speed(speed), Filter(filt), Zero(zero))
        except ValueError:
            return encode_config_ack(1)
        if new.zero is Zero.TARE and self.config.zero is Zero.REMOVE:
            self.tare_counts = self.raw_counts(self.counter)  # rising edge: tare now
        elif new.zero is Zero.REMOVE:
            self.tare_counts = None
        self.config = new
        self.configs_received += 1
        return encode_config_ack(0)
