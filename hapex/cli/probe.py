"""``hapex probe``: the terrain height at a point, by touch, with as little motion as it takes;
``hapex terrain``: the terrain any map implies."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import typer
from rich.console import Console
from rich.table import Table

from hapex.cli import run_options as opt
from hapex.errors import ConfigError, UserError


def register(app: typer.Typer) -> None:
    app.command("probe")(probe)
    app.command("terrain")(terrain_cmd)


def parse_point(text: str) -> tuple[float, float]:
    """``X,Y`` in metres."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 2:
        raise UserError(f"--at {text!r}: expected X,Y in metres (base frame), e.g. --at 0.8,0.05")
    try:
        x, y = float(parts[0]), float(parts[1])
    except ValueError:
        raise UserError(f"--at {text!r}: not a number") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise UserError(f"--at {text!r}: coordinates must be finite")
    return (x, y)


def read_points(path: Path) -> list[tuple[float, float]]:
    """Requests from a file: one ``X,Y`` per line (``#`` comments and blank lines skipped), or a
    JSON list of ``[x, y]`` pairs."""
    try:
        text = Path(path).read_text()
    except FileNotFoundError:
        raise ConfigError(f"request file not found: {path}") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"cannot read request file {path}: {e}") from None
    if text.strip().startswith("["):
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise ConfigError(f"request file {path} is not valid JSON: {e.msg}") from None
        out = []
        for n, item in enumerate(data if isinstance(data, list) else [None]):
            bad = ConfigError(f"request file {path}: entry {n + 1} is not [x, y] in metres")
            if not isinstance(item, list) or len(item) != 2:
                raise bad
            if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in item):
                raise bad
            x, y = float(item[0]), float(item[1])
            if not (math.isfinite(x) and math.isfinite(y)):
                raise bad
            out.append((x, y))
        return out
    points = []
    for n, line in enumerate(text.splitlines(), start=1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        try:
            points.append(parse_point(line))
        except UserError as e:
            raise ConfigError(f"request file {path} line {n}: {e}") from None
    return points


def probe(
    at: list[str] = typer.Option(
        None, "--at", help="X,Y in metres, base frame (repeat for several requests)"
    ),
    at_file: Path = typer.Option(
        None, "--at-file", help="requests, one X,Y per line or a JSON list of [x, y]"
    ),
    grid: str = opt.grid(),
    profile: str = opt.profile(),
    world: str = opt.world(),
    map_file: Path = typer.Option(
        None, "--map", help="start from this map (map.json of an earlier explore or probe run)"
    ),
    fast: bool = opt.fast(),
    out: Path = opt.out("probe"),
    dry_run: bool = opt.dry_run("the descents"),
    json_out: bool = opt.json_out(),
    arm: str = opt.arm(),
    yes: bool = opt.yes(),
    record: bool = opt.record(),
    lookahead: int = typer.Option(
        2, "--lookahead", help="descent levels whose free space is explored at once (>= 1)"
    ),
) -> None:
    """Touch the terrain at X,Y: explore only the free space the descent needs, descend until
    contact, answer the elevation."""
    from hapex.api import probe as probe_api
    from hapex.runtime.safety import sigterm_as_interrupt

    points = [parse_point(a) for a in (at or [])]
    if at_file is not None:
        points += read_points(at_file)
    if not points:
        raise UserError("nothing to probe: give --at X,Y (repeatable) or --at-file FILE")
    with sigterm_as_interrupt():
        summary = probe_api(
            points,
            grid=grid,
            profile=profile,
            world=world,
            map=map_file,
            fast=fast,
            out=out,
            dry_run=dry_run,
            arm=arm,
            yes=yes,
            lookahead=lookahead,
            record=record,
            console=Console(stderr=True),
        ).summary
    if json_out:
        print(json.dumps(summary, default=str))
    else:
        _print_summary(summary, Console())
    sys.stdout.flush()
    code = int(summary.get("exit_code", 0))
    if code:
        raise typer.Exit(code)


def _fmt(v: Any) -> str:
    return f"{v:.4f}" if isinstance(v, float) else ("-" if v is None else str(v))


def _print_summary(s: dict[str, Any], console: Console) -> None:
    if s.get("dry_run"):
        return
    explored = f"{s['cells_explored']} of {s['grid_cells']} cells explored"
    t = Table(title=f"hapex probe ({s['world']}): {explored}")
    for col in ("at (m)", "elevation (m)", "reason", "cells", "detail"):
        t.add_column(col)
    for a in s["answers"]:
        t.add_row(
            ", ".join(f"{v:.3f}" for v in a["at_m"]),
            _fmt(a["elevation_m"]),
            a["reason"],
            str(a["cells_explored"]),
            a["detail"],
        )
    console.print(t)
    console.print(
        f"contacts {s['contacts']}, tool path {s['tool_path_m']:.2f} m, "
        f"sim time {s['sim_time_s']:.1f} s, wall time {s['wall_time_s']:.1f} s; "
        f"map {s['map']}, terrain {s['terrain_file']}"
    )
    if s.get("stopped"):
        console.print(f"stopped: {s['stopped']}")


def terrain_cmd(
    map_file: Path = typer.Argument(..., help="a map.json (explore or probe run)"),
    out: Path = typer.Option(None, "--out", help="write terrain.json here"),
    json_out: bool = typer.Option(False, "--json", help="print terrain.json to stdout"),
) -> None:
    """The terrain a map implies, per column: ground, clearance under overhangs, unknowns."""
    from hapex import mapio
    from hapex.core.terrain import terrain, terrain_to_dict
    from hapex.runtime.terrain_files import read_surface_points

    cells = mapio.load_map(map_file)
    surface = read_surface_points(Path(map_file).parent)
    data = terrain_to_dict(cells.grid, terrain(cells, surface), str(map_file))
    text = json.dumps(data, indent=1)
    if out is not None:
        try:
            Path(out).write_text(text + "\n")
        except OSError as e:
            raise UserError(f"cannot write {out}: {e.strerror}") from None
    if json_out:
        print(json.dumps(data))
        return
    Console().print(_terrain_table(data))


def _terrain_table(data: dict[str, Any]) -> Table:
    """Ground elevation per column: rows are depth (far at the top), columns width."""
    w_n, _, d_n = data["grid"]["shape"]
    t = Table(title="ground elevation (m) per column; '<' below the grid, '?' unknown")
    t.add_column("d \\ w")
    for w in range(w_n - 1, -1, -1):
        t.add_column(str(w), justify="right")
    cols = {tuple(c["index"]): c for c in data["columns"]}
    for d in range(d_n - 1, -1, -1):
        row = [str(d)]
        for w in range(w_n - 1, -1, -1):
            c = cols[(w, d)]
            if c["ground"] == "surface":
                cell = f"{c['ground_m']:.3f}"
                if c["overhang"] == "surface":
                    cell += f"^{c['clearance_m']:.2f}"
            else:
                cell = "<" if c["ground"] == "below_grid" else "?"
            row.append(cell)
        t.add_row(*row)
    return t
