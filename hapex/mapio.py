"""Map files: the JSON map, the append-only journal and resume (exports: :mod:`hapex.map_export`).

The map file (JSON, written atomically: temporary file, fsync, rename)::

    {"format": "hapex-map", "version": 1,
     "grid": {"shape": [W, H, D], "cell_size_m": s, "origin_m": [x, y, z]},
     "cells": [{"index": [w, h, d], "center_m": [x, y, z], "state": "free"},
               {"index": [...], "center_m": [...], "state": "blocked", "reason": "enclosed"},
               ...]}

Positions are in the arm base frame (x forward, y left, z up), metres; indices follow
:mod:`hapex.core.grid`. Every cell is written; a cell missing from a file loads as unknown.
``reason`` is present exactly for the cells that were not reached (out_of_reach, blocked).
A corrected cell (held free, then touched: :meth:`ExplorationMap.correct`) also says what it
was and why it changed: ``{"state": "occupied", "was": "free", "why": "..."}``; the journal's
line of a correction says the same. The contact candidates (:class:`ContactCandidates`, sets of
cells one of which holds a contact) are saved as ``"contact_candidates": [{"cells": [[w, h, d],
...], "target": [w, h, d]}, ...]`` (absent: none), and a journal line ``{"candidates": [...],
"target": [...]}`` records each as it is found.

The journal (JSON lines) holds a header line, then one line per classified cell, each flushed
and fsynced before :meth:`Journal.append` returns: a cell counts as classified once that call
returned. After a kill the last line may be torn (partly written); :func:`read_journal` ignores
a torn last line (it was never acknowledged) and :class:`Journal` cuts it off before
appending again. A bad line anywhere else is corruption and refused.

Every malformed file raises :class:`ConfigError` with one line saying what is wrong.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

from hapex.core.grid import GridSpec, Index
from hapex.core.map import (
    ContactCandidates,
    ExplorationMap,
    MapChange,
)
from hapex.errors import ConfigError
from hapex.map_format import (
    _apply,
    _candidates_from,
    _candidates_to,
    _cell_from_dict,
    _cell_to_dict,
    _describe,
    _int_triple,
    _same_grid,
    grid_from_dict,
    grid_to_dict,
)

#: File names inside a run folder.
MAP_FILE = "map.json"
JOURNAL_FILE = "map.journal.jsonl"

MAP_FORMAT = "hapex-map"
JOURNAL_FORMAT = "hapex-journal"
VERSION = 1


# -- map file ------------------------------------------------------------------------------


def map_to_dict(cells: ExplorationMap) -> dict[str, Any]:
    return {
        "format": MAP_FORMAT,
        "version": VERSION,
        "grid": grid_to_dict(cells.grid),
        "cells": [
            _cell_to_dict(cells.grid, i, s, r, cells.correction(i)) for i, s, r in cells.items()
        ],
        **(
            {"contact_candidates": [_candidates_to(c) for c in cells.candidates()]}
            if cells.candidates()
            else {}
        ),
    }


def map_from_dict(data: object, where: str = "map") -> ExplorationMap:
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a JSON object")
    if data.get("format") != MAP_FORMAT:
        raise ConfigError(f"{where}: not a hapex map (format {data.get('format')!r})")
    if data.get("version") != VERSION:
        raise ConfigError(f"{where}: unsupported map version {data.get('version')!r}")
    grid = grid_from_dict(data.get("grid"), where)
    raw_cells = data.get("cells")
    if not isinstance(raw_cells, list):
        raise ConfigError(f"{where}: 'cells' must be a list")
    cells = ExplorationMap(grid)
    seen: set[Index] = set()
    for n, raw in enumerate(raw_cells):
        cw = f"{where} cell {n + 1}"
        change = _cell_from_dict(raw, grid, cw)
        idx = _int_triple(raw["index"], cw)  # validated above
        if idx in seen:
            raise ConfigError(f"{cw}: cell {list(idx)} is listed twice")
        seen.add(idx)
        if change is not None:
            _apply(cells, change, cw)
    raw_sets = data.get("contact_candidates", [])
    if not isinstance(raw_sets, list) or not all(isinstance(r, dict) for r in raw_sets):
        raise ConfigError(f"{where}: 'contact_candidates' must be a list of objects")
    for n, raw in enumerate(raw_sets):
        _apply(cells, _candidates_from(raw, grid, f"{where} candidates {n + 1}"), where)
    return cells


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def save_map(cells: ExplorationMap, path: Path) -> None:
    """Write the map to ``path`` atomically (a crash leaves the old file or the new one)."""
    path = Path(path)
    text = json.dumps(map_to_dict(cells), indent=1)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)


def load_map(path: Path) -> ExplorationMap:
    """Read and validate a map file; :class:`ConfigError` (one line) when it is not valid."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ConfigError(f"map file not found: {path}") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"cannot read map {path}: {e}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise ConfigError(f"map {path} is not valid JSON: {e.msg} at line {e.lineno}") from None
    return map_from_dict(data, f"map {path}")


# -- journal -------------------------------------------------------------------------------


def _journal_header(grid: GridSpec) -> str:
    return json.dumps({"format": JOURNAL_FORMAT, "version": VERSION, "grid": grid_to_dict(grid)})


def _change_line(change: MapChange) -> str:
    if isinstance(change, ContactCandidates):
        cells = _candidates_to(change)["cells"]
        return json.dumps({"candidates": cells, "target": list(change.target)})
    out: dict[str, Any] = {"index": list(change.index), "state": change.state.value}
    if change.reason is not None:
        out["reason"] = change.reason.value
    if change.was is not None:
        out["was"] = change.was.value
        out["why"] = change.why
    return json.dumps(out)


def _split_journal(data: bytes, where: str) -> tuple[list[str], int]:
    """The complete lines of a journal and the byte length they take (a torn tail excluded).

    A last line without its newline, or one that is not valid JSON, is a torn write.
    """
    lines: list[str] = []
    good_len = 0
    pos = 0
    while pos < len(data):
        nl = data.find(b"\n", pos)
        if nl < 0:
            break  # torn: no newline
        raw = data[pos:nl]
        try:
            text = raw.decode()
            json.loads(text)
        except (UnicodeDecodeError, json.JSONDecodeError):
            if nl + 1 >= len(data):
                break  # torn last line (garbage, then the newline of a later partial write)
            raise ConfigError(f"{where} line {len(lines) + 1} is corrupt") from None
        lines.append(text)
        pos = nl + 1
        good_len = pos
    return lines, good_len


def read_journal(path: Path, grid: GridSpec | None = None) -> tuple[GridSpec, list[MapChange]]:
    """The grid and the changes of a journal (classifications, contact candidates), torn last
    line ignored."""
    path = Path(path)
    where = f"journal {path}"
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"journal not found: {path}") from None
    except OSError as e:
        raise ConfigError(f"cannot read {where}: {e}") from None
    lines, _ = _split_journal(data, where)
    if not lines:
        if grid is not None:
            return grid, []  # killed before the header was on disk: nothing was journaled
        raise ConfigError(f"{where} has no header line")
    header = json.loads(lines[0])
    if not isinstance(header, dict) or header.get("format") != JOURNAL_FORMAT:
        raise ConfigError(f"{where}: not a hapex journal")
    if header.get("version") != VERSION:
        raise ConfigError(f"{where}: unsupported journal version {header.get('version')!r}")
    jgrid = grid_from_dict(header.get("grid"), where)
    if grid is not None and not _same_grid(grid, jgrid):
        raise ConfigError(f"{where} is for {_describe(jgrid)}, not {_describe(grid)}")
    changes: list[MapChange] = []
    for n, text in enumerate(lines[1:], start=2):
        raw = json.loads(text)
        if isinstance(raw, dict) and "candidates" in raw:
            changes.append(_candidates_from(raw, jgrid, f"{where} line {n}"))
            continue
        change = _cell_from_dict(raw, jgrid, f"{where} line {n}")
        if change is None:
            raise ConfigError(f"{where} line {n}: a journal line cannot say 'unknown'")
        changes.append(change)
    return jgrid, changes


class Journal:
    """Append-only journal of classifications; every line is on disk when append returns."""

    def __init__(self, path: Path, grid: GridSpec) -> None:
        self.path = Path(path)
        self.grid = grid
        self._file: BinaryIO | None = None
        self._open()

    def _open(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        data = self.path.read_bytes() if self.path.exists() else b""
        lines, good_len = _split_journal(data, f"journal {self.path}") if data else ([], 0)
        if lines:
            read_journal(self.path, self.grid)  # validates the header and every line
            f = open(self.path, "r+b")  # noqa: SIM115 - kept open for the journal's life
            if good_len < len(data):
                f.truncate(good_len)  # cut a torn last line before appending
            f.seek(0, os.SEEK_END)
            self._file = f
        else:
            self._file = open(self.path, "wb")  # noqa: SIM115
            self._write_line(_journal_header(self.grid))
            _fsync_dir(self.path.parent)

    def _write_line(self, text: str) -> None:
        assert self._file is not None, "journal is closed"
        self._file.write(text.encode() + b"\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def append(self, change: MapChange) -> None:
        self._write_line(_change_line(change))

    def extend(self, changes: Iterable[MapChange]) -> None:
        for c in changes:
            self.append(c)

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> Journal:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def resume_map(folder: Path, grid: GridSpec) -> ExplorationMap:
    """The map of the run in ``folder`` as last known: :data:`MAP_FILE` (if saved), then
    every cell of :data:`JOURNAL_FILE` (if any).

    Both files must describe ``grid``. Replaying a cell the map already holds is a no-op; a
    journal line that contradicts the map is corruption (:class:`ConfigError`).
    """
    return resume_from(grid, Path(folder) / MAP_FILE, Path(folder) / JOURNAL_FILE)


def resume_from(
    grid: GridSpec, map_path: Path | None = None, journal_path: Path | None = None
) -> ExplorationMap:
    """:func:`resume_map` with explicit file paths (a missing file is skipped)."""
    if map_path is not None and Path(map_path).exists():
        cells = load_map(Path(map_path))
        if not _same_grid(cells.grid, grid):
            raise ConfigError(
                f"map {map_path} is for {_describe(cells.grid)}, not {_describe(grid)}"
            )
    else:
        cells = ExplorationMap(grid)
    if journal_path is not None and Path(journal_path).exists():
        _, changes = read_journal(Path(journal_path), grid)
        for n, change in enumerate(changes, start=2):
            _apply(cells, change, f"journal {journal_path} line {n}")
    return cells
