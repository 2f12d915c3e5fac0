"""``hapex bench probe``: ``hapex probe --fast`` over a family of box worlds whose answers are
known (:mod:`hapex.sim.box_worlds`), for BENCHMARKS.md section 6.

Each world (one seed) is probed in one run, every request of it at once; each answer is
checked against the truth: over a box, the elevation within ``--tolerance`` of its top; over
free floor, no elevation and the reason ``no_contact_above_grid_bottom``.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Any

import typer
from rich.console import Console
from rich.table import Table

from hapex.cli.bench import bench_app
from hapex.cli.options import load_profile, parse_grid


def where_in_cell(top_m: float | None, z0_m: float, cell_m: float, layers: int) -> str:
    """What kind of top it is: ``floor``, ``top layer``, ``upper half`` or ``lower half`` of
    its cell."""
    if top_m is None:
        return "floor"
    k, frac = divmod((top_m - z0_m) / cell_m, 1.0)
    if int(k) >= layers - 1:
        return "top layer"
    return "upper half" if frac >= 0.5 else "lower half"


def check(answer: dict[str, Any], top_m: float | None, tolerance_m: float) -> bool:
    if top_m is None:
        return answer["elevation_m"] is None and answer["reason"] == "no_contact_above_grid_bottom"
    e = answer["elevation_m"]
    return e is not None and abs(e - top_m) <= tolerance_m


def wrong(answer: dict[str, Any], top_m: float | None, tolerance_m: float) -> bool:
    """An answer that says something false (worse than none): an elevation over bare floor or
    off the top by more than the tolerance, or no contact down to the grid's bottom over a box."""
    e = answer["elevation_m"]
    if top_m is None:
        return e is not None
    if answer["reason"] == "no_contact_above_grid_bottom":
        return True
    return e is not None and abs(e - top_m) > tolerance_m


@bench_app.command("probe")
def probe_bench(
    grid: str = typer.Option("6x6x4", "--grid"),
    profile: str = typer.Option("sim", "--profile"),
    worlds: int = typer.Option(8, "--worlds", help="how many worlds of the family"),
    seed: int = typer.Option(0, "--seed", help="the first world's seed"),
    boxes: int = typer.Option(3, "--boxes", help="boxes per world"),
    tolerance_m: float = typer.Option(0.01, "--tolerance", help="allowed elevation error (m)"),
    out: Path = typer.Option(None, "--out", help="keep the runs here (default: a temp folder)"),
    json_out: bool = typer.Option(False, "--json"),
) -> None:
    """Probe box worlds of known heights; report each answer against the truth."""
    from hapex.api import probe
    from hapex.sim.box_worlds import box_world, world_toml

    prof = load_profile(profile)
    g = prof.grid.spec(parse_grid(grid))
    rows: list[dict[str, Any]] = []
    runs: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(out) if out is not None else Path(tmp)
        base.mkdir(parents=True, exist_ok=True)
        for k in range(worlds):
            world, requests = box_world(g, seed + k, boxes)
            path = base / f"world-{seed + k}.toml"
            path.write_text(world_toml(world))
            quiet = Console(stderr=True, quiet=True)
            run = probe(
                [r.at_m for r in requests], grid=grid, profile=prof, world=str(path), fast=True,
                out=base / f"run-{seed + k}", record=False, console=quiet,
            )  # fmt: skip
            s = run.summary
            runs.append(
                {"seed": seed + k, "requests": len(requests), "cells_explored": s["cells_explored"],
                 "tool_path_m": s["tool_path_m"], "sim_time_s": s["sim_time_s"],
                 "wall_time_s": s["wall_time_s"], "tool_turns": s.get("tool_turns"),
                 "arm_world_contacts": s.get("arm_world_contacts")}
            )  # fmt: skip
            for r, a in zip(requests, run.answers, strict=True):
                kind = where_in_cell(r.top_m, g.origin_m[2], g.cell_size_m, g.shape[1])
                err = None
                if r.top_m is not None and a["elevation_m"] is not None:
                    err = a["elevation_m"] - r.top_m
                rows.append(
                    {"seed": seed + k, "at_m": list(r.at_m), "truth_m": r.top_m, "kind": kind,
                     "elevation_m": a["elevation_m"], "error_m": err, "reason": a["reason"],
                     "ok": check(a, r.top_m, tolerance_m),
                     "wrong": wrong(a, r.top_m, tolerance_m), "cells_explored": a["cells_explored"],
                     "contacts": a.get("contacts"), "sim_time_s": a.get("sim_time_s"),
                     "direction_deg": a.get("direction_deg"),
                     "directions_tried": a.get("directions_tried"), "attempts": a.get("attempts"),
                     "detail": a["detail"]}
                )  # fmt: skip
    kinds = sorted({r["kind"] for r in rows})
    by_kind = {
        k: {"requests": sum(1 for r in rows if r["kind"] == k),
            "ok": sum(1 for r in rows if r["kind"] == k and r["ok"])}
        for k in kinds
    }  # fmt: skip
    errors = [abs(r["error_m"]) for r in rows if r["error_m"] is not None and r["ok"]]
    summary = {
        "grid": list(g.shape),
        "grid_cells": g.cell_count,
        "worlds": worlds,
        "first_seed": seed,
        "boxes_per_world": boxes,
        "tolerance_m": tolerance_m,
        "requests": len(rows),
        "ok": sum(1 for r in rows if r["ok"]),
        "wrong": sum(1 for r in rows if r["wrong"]),
        "by_kind": by_kind,
        "max_abs_error_m": max(errors) if errors else None,
        "runs": runs,
        "answers": rows,
    }
    if json_out:
        print(json.dumps(summary))
        return
    t = Table(title=f"hapex bench probe: {worlds} box worlds on {g.format_shape()}")
    for col in ("seed", "at (m)", "truth (m)", "kind", "answer (m)", "error (mm)", "reason",
                "cells", "contacts", "sim (s)", "ok"):  # fmt: skip
        t.add_column(col)
    for row in rows:
        t.add_row(
            str(row["seed"]),
            ", ".join(f"{v:.3f}" for v in row["at_m"]),
            "floor" if row["truth_m"] is None else f"{row['truth_m']:.4f}",
            row["kind"],
            "none" if row["elevation_m"] is None else f"{row['elevation_m']:.4f}",
            "" if row["error_m"] is None else f"{1000 * row['error_m']:+.1f}",
            row["reason"],
            str(row["cells_explored"]),
            str(row["contacts"]),
            f"{row['sim_time_s']:.1f}",
            "yes" if row["ok"] else ("WRONG" if row["wrong"] else "NO"),
        )
    c = Console()
    c.print(t)
    c.print(
        f"{summary['ok']} of {summary['requests']} answered right, {summary['wrong']} wrong; "
        "by kind: " + ", ".join(f"{k} {v['ok']}/{v['requests']}" for k, v in by_kind.items())
    )
