"""``hapex workspace``: which grid cells the stick tip reaches at the exploring orientation."""

from __future__ import annotations

import json
import math

import numpy as np
import typer
from rich.console import Console
from rich.text import Text

from hapex.cli.options import DEFAULT_PROFILE, load_profile, parse_grid
from hapex.core.kinematics import ArmModel
from hapex.core.reach import ReachMap, ReachReason, ReachSettings, compute_reach

# One character and colour per reason, for the layer view.
_GLYPH: dict[ReachReason, tuple[str, str]] = {
    ReachReason.IN_REACH: ("#", "green"),
    ReachReason.IK_NOT_CONVERGED: ("x", "red"),
    ReachReason.JOINT_LIMITS: ("L", "magenta"),
    ReachReason.JOINT_JUMP: ("J", "yellow"),
    ReachReason.SINGULAR: ("S", "yellow"),
    ReachReason.BODY_COLLISION: ("B", "cyan"),
    ReachReason.SELF_COLLISION: ("C", "cyan"),
    ReachReason.NOT_CONNECTED: ("?", "white"),
}


def reach_summary(reach: ReachMap, model: ArmModel, profile_name: str) -> dict[str, object]:
    """The JSON-ready summary of a reach table (base frame, metres)."""
    grid = reach.grid
    return {
        "profile": profile_name,
        "grid": list(grid.shape),
        "cell_size_m": grid.cell_size_m,
        "origin_m": list(grid.origin_m),
        "cells": grid.cell_count,
        "in_reach": reach.in_reach_count,
        "out_of_reach": reach.out_of_reach_count,
        "fraction_in_reach": reach.fraction_in_reach,
        "reasons": {
            r.value: n for r, n in sorted(reach.reason_counts().items(), key=lambda kv: kv[0].value)
        },
        "start_cell": list(reach.start_index),
        "max_neighbour_joint_step_deg": math.degrees(reach.max_neighbour_step_rad(model)),
    }


def _print_layers(console: Console, reach: ReachMap) -> None:
    w_n, h_n, d_n = reach.grid.shape
    console.print(
        "Layers by depth d (nearest first), seen from behind the arm looking forward (+x): "
        "left column = largest y, top row = highest z."
    )
    legend = Text("legend: ")
    for reason, (ch, colour) in _GLYPH.items():
        legend.append(ch, style=f"bold {colour}")
        legend.append(f" {reason.value}  ")
    console.print(legend)
    for d in range(d_n):
        x0 = reach.grid.origin_m[0] + d * reach.grid.cell_size_m
        console.print(f"[bold]d = {d}[/bold]  (x {x0:.3f}..{x0 + reach.grid.cell_size_m:.3f} m)")
        for h in reversed(range(h_n)):
            line = Text(f"h{h:>2} ")
            for w in reversed(range(w_n)):
                ch, colour = _GLYPH[reach.cells[(w, h, d)].reason]
                line.append(ch + " ", style=colour)
            console.print(line)


def workspace(
    grid: str = typer.Option(
        "", "--grid", "-g", help="Grid WIDTHxHEIGHTxDEPTH in cells (default: the profile's)."
    ),
    profile: str = typer.Option(DEFAULT_PROFILE, "--profile", "-p", help="Profile name or path."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """Solve IK for every cell centre, seeded cell to cell, and show which cells are in reach."""
    shape = parse_grid(grid) if grid else None
    prof = load_profile(profile)
    model = ArmModel.from_profile(prof)
    spec = prof.grid.spec(shape)
    settings = ReachSettings(min_singular_value=prof.motion.singular_value_min)
    reach = compute_reach(model, spec, np.array(prof.ready_rad), settings)
    summary = reach_summary(reach, model, prof.name)
    if as_json:
        print(json.dumps(summary))
        return
    console = Console()
    console.print(
        f"profile [bold]{prof.name}[/bold]: grid {spec.format_shape()} of "
        f"{spec.cell_size_m:.3f} m cells, corner at "
        f"({', '.join(f'{v:.3f}' for v in spec.origin_m)}) m in the arm base frame"
    )
    _print_layers(console, reach)
    console.print(
        f"in reach: [bold]{reach.in_reach_count}[/bold] of {spec.cell_count} cells "
        f"({100.0 * reach.fraction_in_reach:.1f}%); out of reach: {reach.out_of_reach_count}"
    )
    for reason, n in summary["reasons"].items():  # type: ignore[attr-defined]
        console.print(f"  {reason}: {n}")


def register(app: typer.Typer) -> None:
    app.command("workspace")(workspace)
