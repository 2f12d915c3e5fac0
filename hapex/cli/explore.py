"""``hapex explore``: the main job, on the simulated rig by default."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import typer
from rich.console import Console
from rich.table import Table

from hapex.cli.options import load_profile, parse_grid
from hapex.errors import UserError


def register(app: typer.Typer) -> None:
    app.command("explore")(explore)


def explore(
    grid: str = typer.Option(None, "--grid", help="WIDTHxHEIGHTxDEPTH in cells [default: 10x10x6]"),
    profile: str = typer.Option("sim", "--profile", help="profile name or path"),
    world: str = typer.Option(
        "", "--world", help="simulated world name or path (default: the profile's)"
    ),
    planner: str = typer.Option(
        None, "--planner", help="sweep, compact, neural or random [default: sweep]"
    ),
    seed: int = typer.Option(None, "--seed", help="seed of every random choice [default: 0]"),
    fast: bool = typer.Option(False, "--fast", help="simulated clock, faster than real time"),
    out: Path = typer.Option(None, "--out", help="run folder (default runs/<time>-explore)"),
    resume: bool = typer.Option(False, "--resume", help="continue the run in --out"),
    dry_run: bool = typer.Option(
        False, "--dry-run", help="show the workspace and first moves; move nothing"
    ),
    json_out: bool = typer.Option(False, "--json", help="last line of stdout: one JSON summary"),
    arm: str = typer.Option("", "--arm", help="arm driver override: mock, kinova-usb, kinova-can"),
    yes: bool = typer.Option(False, "--yes", help="confirm motion of real hardware in advance"),
    blend: bool = typer.Option(
        True, "--blend/--no-blend", help="extend collinear probes without stopping"
    ),
) -> None:
    """Explore the grid by touch and write the map."""
    from hapex.runtime.explore_session import ExploreRequest, run_explore
    from hapex.runtime.safety import sigterm_as_interrupt

    if resume and out is None:
        raise UserError("--resume needs --out DIR: the folder of the run to continue")
    previous = _previous_args(out) if resume else {}
    shape = parse_grid(grid or previous.get("grid") or "10x10x6")
    planner = planner or previous.get("planner") or "sweep"
    seed = seed if seed is not None else int(previous.get("seed", 0))
    world = world or previous.get("world", "")
    if seed < 0:
        raise UserError(f"--seed must be a non-negative integer, got {seed}")
    prof = load_profile(profile)
    req = ExploreRequest(
        profile=prof,
        shape=shape,
        world=world or prof.world,
        planner=planner,
        seed=seed,
        fast=fast,
        out=out,
        resume=resume,
        dry_run=dry_run,
        arm=arm,
        yes=yes,
        blend=blend,
    )
    console = Console(stderr=True)
    with sigterm_as_interrupt():
        summary = run_explore(req, console)
    if not json_out:
        _print_summary(summary, Console())
    else:
        print(json.dumps(summary, default=str))
    sys.stdout.flush()
    code = int(summary.get("exit_code", 0))
    if code:
        raise typer.Exit(code)


def _previous_args(out: Path) -> dict[str, str]:
    """What the run being resumed was started with (grid, planner, seed, world)."""
    cfg = Path(out) / "config.json"
    if not cfg.exists():
        return {}  # the map and journal, checked next, say whether there is a run to resume
    try:
        args = json.loads(cfg.read_text()).get("args", {})
    except (OSError, ValueError) as e:
        raise UserError(f"cannot read {cfg}: {e}") from None
    shape = args.get("shape", "")
    if isinstance(shape, str) and shape.startswith("("):
        shape = "x".join(p.strip() for p in shape.strip("()").split(","))
    return {
        "grid": shape,
        "planner": args.get("planner", ""),
        "seed": args.get("seed", "0"),
        "world": args.get("world", ""),
    }


def _print_summary(s: dict[str, Any], console: Console) -> None:
    if s.get("dry_run"):
        return
    t = Table(
        title=f"hapex explore {s['grid'][0]}x{s['grid'][1]}x{s['grid'][2]} "
        f"({s['planner']}, world {s['world']})"
    )
    t.add_column("")
    t.add_column("value", justify="right")
    for state, n in s["cells"].items():
        t.add_row(f"cells {state}", str(n))
    for key in (
        "moves",
        "bumps",
        "transits",
        "contacts",
        "grid_path_m",
        "tool_path_m",
        "max_overtravel_m",
        "sim_time_s",
        "wall_time_s",
    ):
        v = s.get(key)
        t.add_row(key, f"{v:.3f}" if isinstance(v, float) else str(v))
    t.add_row("map", str(s.get("map")))
    if s.get("stopped"):
        t.add_row("stopped", str(s["stopped"]))
    console.print(t)
