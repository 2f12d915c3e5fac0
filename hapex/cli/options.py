"""Shared command-line parsing helpers (raise hapex errors, never tracebacks)."""

from __future__ import annotations

from hapex.config import DEFAULT_PROFILE, Profile, load_profile
from hapex.core.grid import parse_grid

__all__ = ["DEFAULT_PROFILE", "Profile", "load_profile", "parse_grid", "parse_floats"]


def parse_floats(text: str, count: int, what: str) -> tuple[float, ...]:
    """Parse ``a,b,c`` into exactly ``count`` floats."""
    from hapex.errors import UserError

    parts = [p.strip() for p in text.split(",") if p.strip()]
    if len(parts) != count:
        raise UserError(f"{what}: expected {count} comma-separated numbers, got {len(parts)}")
    try:
        return tuple(float(p) for p in parts)
    except ValueError:
        raise UserError(f"{what}: not a number in {text!r}") from None
