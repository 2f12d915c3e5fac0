"""``hapex bench realtime``: a real-clock explore of a small grid beside busy processes."""

from __future__ import annotations

import json

import typer
from rich.console import Console
from rich.table import Table

from hapex.cli.bench import bench_app
from hapex.cli.options import load_profile, parse_grid
from hapex.errors import UserError


def _ms(v: float | None) -> str:
    return "n/a" if v is None else f"{v * 1000:.2f} ms"


@bench_app.command("realtime")
def realtime(
    grid: str = typer.Option("3x2x1", "--grid", help="WIDTHxHEIGHTxDEPTH in cells"),
    busy: int = typer.Option(1, "--busy", help="busy background processes to run beside it"),
    profile: str = typer.Option("sim", "--profile", help="profile name or path"),
    world: str = typer.Option("", "--world", help="simulated world (default: the profile's)"),
    planner: str = typer.Option("sweep", "--planner"),
    seed: int = typer.Option(0, "--seed"),
    json_out: bool = typer.Option(False, "--json", help="one JSON object"),
) -> None:
    """Explore a small grid on the real clock with N busy processes; report the loop timing."""
    from hapex.runtime.bench_realtime import run_realtime

    if busy < 0:
        raise UserError(f"--busy must be 0 or more, got {busy}")
    r = run_realtime(load_profile(profile), parse_grid(grid), busy, world, planner, seed)
    if json_out:
        print(json.dumps(r, default=str))
        return
    t = Table(title=f"hapex bench realtime {grid}, {busy} busy process(es), real clock")
    t.add_column("figure")
    t.add_column("measured", justify="right")
    t.add_column("target", justify="right")
    late, comp = r["loop_lateness_s"], r["loop_compute_s"]
    t.add_row("completed", str(r["completed"]), "True")
    t.add_row("step lateness p50", _ms(late["p50"]), "")
    t.add_row("step lateness p99", _ms(late["p99"]), "<= 5 ms")
    t.add_row("step lateness max", _ms(late["max"]), "<= 30 ms")
    t.add_row("step compute p50 / p99 / max", " / ".join(_ms(comp[k]) for k in comp), "")
    t.add_row("late stops", str(r["late_stops"]), "0")
    t.add_row("holds at rest (repeated lateness)", str(len(r["late_holds"])), "0")
    t.add_row("scheduling", str(r["scheduling"]), "")
    t.add_row("load average (before / after)", " / ".join(map(str, r["load_average_1min"])), "")
    Console().print(t)
    if r["stopped"]:
        Console(stderr=True).print(f"stopped: {r['stopped']}")
