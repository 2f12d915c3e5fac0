"""The parts of the map files that are pure data: the grid header, one cell, one contact
candidate set, each to and from its JSON form (:mod:`hapex.mapio` reads and writes the files)."""

from __future__ import annotations

import math
from typing import Any

from hapex.core.grid import CellState, GridSpec, Index
from hapex.core.map import (
    Classification,
    ContactCandidates,
    ExplorationMap,
    MapChange,
    MapConflict,
    Reason,
)
from hapex.errors import ConfigError

_CENTER_TOLERANCE_M = 1e-6


# -- grid header ---------------------------------------------------------------------------


def grid_to_dict(grid: GridSpec) -> dict[str, Any]:
    return {
        "shape": list(grid.shape),
        "cell_size_m": grid.cell_size_m,
        "origin_m": list(grid.origin_m),
    }


def _number(value: object, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{where}: expected a finite number, got {value!r}")
    return float(value)


def _triple(value: object, where: str) -> list[object]:
    if not isinstance(value, list) or len(value) != 3:
        raise ConfigError(f"{where}: expected a list of 3 values, got {value!r}")
    return value


def _int_triple(value: object, where: str) -> tuple[int, int, int]:
    items = _triple(value, where)
    out = []
    for v in items:
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(f"{where}: expected 3 integers, got {value!r}")
        out.append(v)
    return (out[0], out[1], out[2])


def grid_from_dict(data: object, where: str) -> GridSpec:
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: 'grid' must be an object")
    for key in ("shape", "cell_size_m", "origin_m"):
        if key not in data:
            raise ConfigError(f"{where}: grid has no {key!r}")
    shape = _int_triple(data["shape"], f"{where}: grid shape")
    if min(shape) < 1:
        raise ConfigError(f"{where}: grid shape must be 3 positive integers, got {list(shape)}")
    size = _number(data["cell_size_m"], f"{where}: grid cell_size_m")
    if size <= 0.0:
        raise ConfigError(f"{where}: grid cell_size_m must be positive, got {size}")
    origin = [_number(v, f"{where}: grid origin_m") for v in _triple(data["origin_m"], where)]
    return GridSpec(
        shape=shape,
        cell_size_m=size,
        origin_m=(origin[0], origin[1], origin[2]),
    )


def _same_grid(a: GridSpec, b: GridSpec) -> bool:
    return (
        a.shape == b.shape
        and math.isclose(a.cell_size_m, b.cell_size_m, rel_tol=1e-9)
        and all(
            math.isclose(x, y, abs_tol=1e-9) for x, y in zip(a.origin_m, b.origin_m, strict=True)
        )
    )


def _describe(grid: GridSpec) -> str:
    return f"{grid.format_shape()} cells of {grid.cell_size_m} m at {grid.origin_m}"


# -- cells ---------------------------------------------------------------------------------


def _cell_from_dict(raw: object, grid: GridSpec, where: str) -> Classification | None:
    """Parse one cell entry; None for an unknown cell."""
    if not isinstance(raw, dict):
        raise ConfigError(f"{where}: expected an object")
    index: Index = _int_triple(raw.get("index"), f"{where} index")
    if not grid.contains(index):
        raise ConfigError(f"{where}: index {list(index)} is outside the grid {grid.format_shape()}")
    try:
        state = CellState(raw.get("state"))
    except ValueError:
        names = ", ".join(s.value for s in CellState)
        raise ConfigError(f"{where}: unknown state {raw.get('state')!r} ({names})") from None
    reason: Reason | None = None
    if "reason" in raw and raw["reason"] is not None:
        try:
            reason = Reason(raw["reason"])
        except ValueError:
            names = ", ".join(r.value for r in Reason)
            raise ConfigError(f"{where}: unknown reason {raw['reason']!r} ({names})") from None
    if "center_m" in raw:
        center = [_number(v, f"{where} center_m") for v in _triple(raw["center_m"], where)]
        expected = grid.center_m(index)
        if any(abs(a - b) > _CENTER_TOLERANCE_M for a, b in zip(center, expected, strict=True)):
            raise ConfigError(
                f"{where}: center_m {center} does not match cell {list(index)} of the grid "
                f"(expected {[round(v, 6) for v in expected]})"
            )
    was: CellState | None = None
    if raw.get("was") is not None:
        if raw["was"] != CellState.FREE.value or state is not CellState.OCCUPIED:
            raise ConfigError(
                f"{where}: only a free cell can be corrected to occupied, not "
                f"{raw['was']!r} to {state.value!r}"
            )
        was = CellState.FREE
    why = raw.get("why", "")
    if not isinstance(why, str):
        raise ConfigError(f"{where}: 'why' must be a string")
    if state is CellState.UNKNOWN:
        if reason is not None:
            raise ConfigError(f"{where}: an unknown cell cannot have a reason")
        return None
    return Classification(index, state, reason, was, why if was is not None else "")


def _cell_to_dict(
    grid: GridSpec,
    index: Index,
    state: CellState,
    reason: Reason | None,
    corrected: Classification | None = None,
) -> dict:
    out: dict[str, Any] = {
        "index": list(index),
        "center_m": [round(v, 9) for v in grid.center_m(index)],
        "state": state.value,
    }
    if reason is not None:
        out["reason"] = reason.value
    if corrected is not None and corrected.was is not None:
        out["was"] = corrected.was.value
        out["why"] = corrected.why
    return out


def _candidates_from(raw: dict[str, Any], grid: GridSpec, where: str) -> ContactCandidates:
    cells = raw.get("cells", raw.get("candidates"))
    if not isinstance(cells, list) or not cells:
        raise ConfigError(f"{where}: contact candidates need a non-empty list of cells")
    out = []
    for v in [*cells, raw.get("target")]:
        index = _int_triple(v, f"{where} contact candidates")
        if not grid.contains(index):
            raise ConfigError(f"{where}: index {list(index)} is outside the grid")
        out.append(index)
    return ContactCandidates(frozenset(out[:-1]), out[-1])


def _candidates_to(c: ContactCandidates) -> dict[str, Any]:
    return {"cells": [list(i) for i in sorted(c.cells)], "target": list(c.target)}


def _apply(cells: ExplorationMap, change: MapChange, where: str) -> None:
    try:
        cells.apply(change)
    except MapConflict as e:
        raise ConfigError(f"{where}: {e}") from None
