"""``hapex bench explore``: full-rig runs of ``hapex explore --fast`` for BENCHMARKS.md."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from hapex.cli.bench import bench_app
from hapex.cli.options import load_profile, parse_grid


@bench_app.command("explore")
def explore_bench(
    grid: str = typer.Option("10x10x6", "--grid"),
    profile: str = typer.Option("sim", "--profile"),
    world: list[str] = typer.Option(["benchmark", "empty"], "--world"),
    planner: list[str] = typer.Option(["sweep", "compact"], "--planner"),
    seed: int = typer.Option(0, "--seed"),
    json_out: bool = typer.Option(False, "--json"),
) -> None:
    """Explore on the simulated rig (simulated clock) and report path, time and cells."""
    from hapex.runtime.explore_session import ExploreRequest, run_explore

    shape = parse_grid(grid)
    prof = load_profile(profile)
    quiet = Console(stderr=True, quiet=True)
    rows = []
    for w in world:
        for p in planner:
            with tempfile.TemporaryDirectory() as tmp:
                req = ExploreRequest(
                    profile=prof,
                    shape=shape,
                    world=w,
                    planner=p,
                    seed=seed,
                    fast=True,
                    out=Path(tmp) / "run",
                )
                s = run_explore(req, quiet)
            s.pop("map", None)
            s.pop("run_dir", None)
            rows.append(s)
    if json_out:
        print(json.dumps(rows, default=str))
        return
    t = Table(title=f"hapex bench explore {grid} (profile {prof.name}, --fast)")
    for col in (
        "world",
        "planner",
        "free",
        "occupied",
        "out of reach",
        "blocked",
        "grid path",
        "tool path",
        "sim time",
        "budget 1.3x",
        "speed-up",
        "contacts",
        "overtravel",
    ):
        t.add_column(col, justify="right")
    for s in rows:
        c = s["cells"]
        t.add_row(
            s["world"],
            s["planner"],
            str(c["free"]),
            str(c["occupied"]),
            str(c["out_of_reach"]),
            str(c["blocked"]),
            f"{s['grid_path_m']:.2f} m",
            f"{s['tool_path_m']:.2f} m",
            f"{s['sim_time_s']:.0f} s",
            f"{s['time_budget_s']:.0f} s",
            f"{s['speedup']:.1f}x",
            str(s["contacts"]),
            f"{s['max_overtravel_m'] * 1000:.1f} mm",
        )
    Console().print(t)
