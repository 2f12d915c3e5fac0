"""One exception tree for hapex.

The CLI turns every :class:`HapexError` into one line on stderr and an exit code:
``UserError`` (a mistake in what the user typed or named: bad grid string, unknown profile,
missing port, corrupt file) exits 2; ``HardwareError`` exits 3; ``SafetyStop`` exits 4.
"""

from __future__ import annotations


class HapexError(Exception):
    """Root of every error hapex raises on purpose."""

    exit_code = 1


class UserError(HapexError):
    """Something the user asked for cannot be done as asked; fix the input and retry."""

    exit_code = 2


class ConfigError(UserError):
    """A profile, world, calibration or map file is missing, unreadable or malformed."""


class GridSpecError(UserError):
    """A grid string such as ``10x10x6`` is malformed."""


class KinematicsError(HapexError):
    """A kinematic computation failed (for example IK did not converge)."""


class HardwareError(HapexError):
    """A device is missing, refused, or failed while in use."""

    exit_code = 3


class SafetyStop(HapexError):
    """Motion was stopped for a safety reason (collision predicted, singularity, fault)."""

    exit_code = 4
