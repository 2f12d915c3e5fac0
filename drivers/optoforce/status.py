"""The DAQ's 16-bit status word, decoded into named faults.

Bit layout (hardware.md, section 1):

- bits 15-13: DAQ error code (1 = DAQ error, 2 = communication error; 4 is undocumented);
- bits 12-10: sensor error code (1 = not detected, 2 = failure, 4 = temperature);
- bits 9..4: overload of Fx, Fy, Fz, Tx, Ty, Tz (bit 9 = Fx ... bit 4 = Tz);
- bit 3: several sensors in error;
- bits 2-0: number of the faulty sensor.

The error codes take the values 1, 2 and 4, so every code is one bit and the whole word maps
onto one :class:`Fault` flag plus the faulty-sensor number.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Flag


class Fault(Flag):
    """Named faults of a status word (empty flag: no fault)."""

    NONE = 0
    OVERLOAD_TZ = 1 << 4
    OVERLOAD_TY = 1 << 5
    OVERLOAD_TX = 1 << 6
    OVERLOAD_FZ = 1 << 7
    OVERLOAD_FY = 1 << 8
    OVERLOAD_FX = 1 << 9
    SENSOR_NOT_DETECTED = 1 << 10
    SENSOR_FAILURE = 1 << 11
    SENSOR_TEMPERATURE = 1 << 12
    DAQ_ERROR = 1 << 13
    COMMUNICATION_ERROR = 1 << 14
    DAQ_ERROR_UNDOCUMENTED = 1 << 15
    SEVERAL_SENSORS = 1 << 3


OVERLOADS = (
    Fault.OVERLOAD_FX
    | Fault.OVERLOAD_FY
    | Fault.OVERLOAD_FZ
    | Fault.OVERLOAD_TX
    | Fault.OVERLOAD_TY
    | Fault.OVERLOAD_TZ
)
ERRORS = (
    Fault.SENSOR_NOT_DETECTED
    | Fault.SENSOR_FAILURE
    | Fault.SENSOR_TEMPERATURE
    | Fault.DAQ_ERROR
    | Fault.COMMUNICATION_ERROR
    | Fault.DAQ_ERROR_UNDOCUMENTED
    | Fault.SEVERAL_SENSORS
)
_FAULT_MASK = 0xFFF8
_SENSOR_NUMBER_MASK = 0x0007

_NAMES = {
    Fault.OVERLOAD_FX: "overload Fx",
    Fault.OVERLOAD_FY: "overload Fy",
    Fault.OVERLOAD_FZ: "overload Fz",
    Fault.OVERLOAD_TX: "overload Tx",
    Fault.OVERLOAD_TY: "overload Ty",
    Fault.OVERLOAD_TZ: "overload Tz",
    Fault.SENSOR_NOT_DETECTED: "sensor not detected",
    Fault.SENSOR_FAILURE: "sensor failure",
    Fault.SENSOR_TEMPERATURE: "sensor temperature error",
    Fault.DAQ_ERROR: "DAQ error",
    Fault.COMMUNICATION_ERROR: "DAQ communication error",
    Fault.DAQ_ERROR_UNDOCUMENTED: "undocumented DAQ error (code 4)",
    Fault.SEVERAL_SENSORS: "several sensors in error",
}


@dataclass(frozen=True, slots=True)
class Status:
    """A decoded status word."""

    word: int
    faults: Fault
    faulty_sensor: int

    @classmethod
    def decode(cls, word: int) -> Status:
        if not 0 <= word <= 0xFFFF:
            raise ValueError(f"status word out of range: {word}")
        return cls(word, Fault(word & _FAULT_MASK), word & _SENSOR_NUMBER_MASK)

    @property
    def ok(self) -> bool:
        """True when no error and no overload is flagged."""
        return self.faults == Fault.NONE

    @property
    def overloaded(self) -> bool:
        return bool(self.faults & OVERLOADS)

    @property
    def in_error(self) -> bool:
        return bool(self.faults & ERRORS)

    def names(self) -> list[str]:
        """Human-readable names of every flagged fault, most severe first."""
        order = sorted(_NAMES, key=lambda f: -f.value)
        out = [_NAMES[f] for f in order if f in self.faults]
        if out and self.faulty_sensor:
            out.append(f"faulty sensor #{self.faulty_sensor}")
        return out

    def describe(self) -> str:
        return "ok" if self.ok else "; ".join(self.names())


def encode_status(faults: Fault = Fault.NONE, faulty_sensor: int = 0) -> int:
    """The status word for ``faults`` (used by the emulator and the simulated sensor)."""
    if not 0 <= faulty_sensor <= 7:
        raise ValueError("faulty_sensor is a 3-bit number (0..7)")
    return (faults.value & _FAULT_MASK) | faulty_sensor
