"""``hapex show RUN``: the map of a run, as text layers or (``--png FILE``) a picture.

``RUN`` is a run folder (its ``map.json``, or the journal of a run that was cut short) or a map
file. The text shows every layer and the terrain per column; the picture (``hapex.ui.mapplot``)
the grid in 3D by state, every layer and the terrain (ground and clearance per column).
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from hapex import mapio
from hapex.core.map import ExplorationMap
from hapex.core.terrain import ColumnTerrain, terrain
from hapex.errors import UserError
from hapex.ui.live import counts_text
from hapex.ui.mapplot import LEGEND, ShowData
from hapex.ui.terrain_view import terrain_lines

CHAR = {"free": ".", "occupied": "#", "out_of_reach": "x", "blocked": "+", "unknown": "?"}


def load_run_map(run: Path) -> tuple[ExplorationMap, str]:
    """The map of a run folder (map.json, else its journal) or of a map file; and a title."""
    run = Path(run)
    if run.is_dir():
        map_file = run / mapio.MAP_FILE
        journal = run / mapio.JOURNAL_FILE
        if map_file.is_file():
            cells = mapio.load_map(map_file)
        elif journal.is_file():
            grid, changes = mapio.read_journal(journal)
            cells = ExplorationMap(grid)
            for ch in changes:
                cells.apply(ch)
        else:
            raise UserError(f"{run} holds no map ({mapio.MAP_FILE} or {mapio.JOURNAL_FILE})")
        return cells, _title(run)
    if run.is_file():
        return mapio.load_map(run), run.stem
    raise UserError(f"no run folder or map file {run}")


def run_terrain(run: Path, cells: ExplorationMap) -> list[ColumnTerrain]:
    """The terrain of the map, the ground refined by the run folder's contact points."""
    from hapex.runtime.terrain_files import read_surface_points

    return terrain(cells, read_surface_points(run) if run.is_dir() else [])


def _title(run: Path) -> str:
    try:
        s = json.loads((run / "summary.json").read_text())
        return f"{run.name} ({s.get('planner', '?')}, world {s.get('world', '?')})"
    except (OSError, ValueError):
        return run.name


def text_layers(cells: ExplorationMap) -> list[str]:
    """Each layer as rows of characters, seen from the robot (+y on the left, height up)."""
    w_n, h_n, d_n = cells.grid.shape
    lines = []
    for d in range(d_n):
        counts: dict[str, int] = {}
        for i in cells.layer(d):
            counts[cells.state(i).value] = counts.get(cells.state(i).value, 0) + 1
        lines.append(f"layer {d}: {counts_text(counts)}")
        for h in reversed(range(h_n)):
            row = "".join(CHAR[cells.state((w, h, d)).value] for w in reversed(range(w_n)))
            lines.append("  " + " ".join(row))
    lines.append("   ".join(f"{CHAR[s.value]} {s.value}" for s in LEGEND))
    return lines


def show(
    run: Path = typer.Argument(..., help="run folder (or a map.json)"),
    png: Path = typer.Option(None, "--png", help="write a picture of the map to this PNG file"),
) -> None:
    """Show a run's map and its terrain: as text, or a picture with --png."""
    cells, title = load_run_map(run)
    columns = run_terrain(Path(run), cells)
    if png is None:
        for line in text_layers(cells):
            print(line)
        for line in terrain_lines(cells.grid, columns):
            print(line)
        return
    if png.suffix.lower() != ".png":
        raise UserError(f"--png needs a file name ending in .png, got {png}")
    from hapex.ui.mapplot import render_png

    try:
        path = render_png(ShowData(cells, title, {"terrain": columns}), png)
    except OSError as e:
        raise UserError(f"cannot write {png}: {e.strerror or e}") from None
    print(f"map picture written: {path} ({counts_text(cells.counts_by_name())})")


def register(app: typer.Typer) -> None:
    app.command("show")(show)
