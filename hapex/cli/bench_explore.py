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


def _late(p: dict) -> str:  # type: ignore[type-arg]
    if p["p99"] is None:
        return "n/a"
    return f"{p['p99'] * 1000:.1f} / {p['max'] * 1000:.1f} ms"


@bench_app.command("explore")
def explore_bench(
    grid: str = typer.Option("10x10x6", "--grid"),
    profile: str = typer.Option("sim", "--profile"),
    world: list[str] = typer.Option(["benchmark", "empty"], "--world"),
    planner: list[str] = typer.Option(["sweep", "compact"], "--planner"),
    seed: int = typer.Option(0, "--seed"),
    json_out: bool = typer.Option(False, "--json"),
    with_oracle: bool = typer.Option(
        True, "--oracle/--no-oracle", help="completeness against the ground-truth oracle"
    ),
    real_clock: bool = typer.Option(
        False, "--real-clock", help="run on the real clock (as on hardware) instead of --fast"
    ),
) -> None:
    """Explore on the simulated rig (simulated clock, or the real one with --real-clock) and
    report path, time, cells, the control loop's step lateness and compute, and the
    completeness against the oracle: the cells some candidate probe could classify with full
    knowledge of the world."""
    from hapex import mapio
    from hapex.core.world import load_world
    from hapex.runtime.bench_oracle import oracle_report, world_oracle
    from hapex.runtime.direction_setup import direction_passes
    from hapex.runtime.explore_session import ExploreRequest, run_explore
    from hapex.sim.audit import sliver_depths_m

    shape = parse_grid(grid)
    prof = load_profile(profile)
    quiet = Console(stderr=True, quiet=True)
    rows = []
    spec = prof.grid.spec(shape)
    # The candidate directions' reach tables, built once: for the oracle and every run.
    passes = direction_passes(prof, spec)
    for w in world:
        world_boxes = load_world(w)
        truth = world_oracle(prof, spec, world_boxes, passes) if with_oracle else None
        for p in planner:
            with tempfile.TemporaryDirectory() as tmp:
                req = ExploreRequest(
                    profile=prof,
                    shape=shape,
                    world=w,
                    planner=p,
                    seed=seed,
                    fast=not real_clock,
                    yes=True,
                    out=Path(tmp) / "run",
                    passes=tuple(passes),
                )
                s = run_explore(req, quiet)
                if truth is not None:
                    s.update(oracle_report(truth, mapio.load_map(Path(s["map"]))))
                    # How far a box reaches into each of those cells: a free cell holding a
                    # sliver no probe line crossed reaches in less than half a cell.
                    s["against_truth_reach_m"] = sliver_depths_m(
                        spec, world_boxes, s["against_truth"]
                    )
            s.pop("map", None)
            s.pop("run_dir", None)
            rows.append(s)
    if json_out:
        print(json.dumps(rows, default=str))
        return
    clock_name = "real clock" if real_clock else "--fast"
    t = Table(title=f"hapex bench explore {grid} (profile {prof.name}, {clock_name})")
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
        "false contacts",
        "overtravel",
        "complete",
        "missed",
        "lateness p99 / max",
        "compute p99",
        "late stops",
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
            f"{s['speedup']:.1f}x" if s["speedup"] else "1x",
            str(s["contacts"]),
            "-" if s.get("false_contacts") is None else str(s["false_contacts"]),
            f"{s['max_overtravel_m'] * 1000:.1f} mm",
            f"{s['completeness']:.1%}" if "completeness" in s else "-",
            str(len(s["missed_cells"])) if "missed_cells" in s else "-",
            _late(s["loop_lateness_s"]),
            f"{s['loop_compute_s']['p99'] * 1000:.2f} ms"
            if s["loop_compute_s"]["p99"] is not None
            else "n/a",
            str(s["late_stops"]),
        )
    Console().print(t)
    for s in rows:
        if s.get("missed_cells"):
            cells = ", ".join(str(tuple(i)) for i in s["missed_cells"])
            Console().print(f"{s['world']} / {s['planner']}: missed {cells}")
        if s.get("against_truth"):
            Console().print(
                f"{s['world']} / {s['planner']}: AGAINST THE TRUTH {s['against_truth']} "
                f"(a box reaches {s.get('against_truth_reach_m')} m into each)"
            )


@bench_app.command("oracle")
def oracle_bench(
    grid: str = typer.Option("10x10x6", "--grid"),
    profile: str = typer.Option("sim", "--profile"),
    world: list[str] = typer.Option(["benchmark"], "--world"),
    dense: bool = typer.Option(
        False,
        "--dense",
        help="also the upper bound: every cell the candidates leave, over a dense set of "
        "directions (hemisphere facing the grid), several IK seeds each",
    ),
    step_deg: float = typer.Option(10.0, "--step-deg", help="the dense set's pitch/yaw step"),
    json_out: bool = typer.Option(False, "--json"),
) -> None:
    """The ground-truth oracle alone (no run): the cells the profile's candidate directions
    could probe with full knowledge of the world, and, with --dense, how many more any
    direction could and why each cell left cannot."""
    from hapex.core.oracle import reachable_free
    from hapex.core.world import load_world
    from hapex.errors import UserError
    from hapex.runtime.bench_oracle import dense_report, world_oracle
    from hapex.runtime.direction_setup import direction_passes

    if not 1.0 <= step_deg <= 45.0:
        raise UserError(f"--step-deg must be between 1 and 45 degrees, got {step_deg:g}")
    prof = load_profile(profile)
    spec = prof.grid.spec(parse_grid(grid))
    worlds = [load_world(w) for w in world]
    passes = direction_passes(prof, spec)
    rows = []
    for w in worlds:
        truth = world_oracle(prof, spec, w, passes)
        free = reachable_free(spec, truth.occupied)
        row: dict = {  # type: ignore[type-arg]
            "world": w.name,
            "directions": len(passes),
            "occupied": len(truth.occupied),
            "free_reachable": len(free),
            "oracle_probeable": len(truth.probeable),
            "blocked_at_best": spec.cell_count - len(truth.probeable),
        }
        if dense:
            row.update(dense_report(prof, spec, w, passes, truth, step_deg))
        rows.append(row)
    if json_out:
        print(json.dumps(rows, default=str))
        return
    con = Console()
    for r in rows:
        con.print(
            f"{r['world']}: {r['directions']} candidate directions, {r['oracle_probeable']} "
            f"probe-able, {r['blocked_at_best']} blocked at best ({r['occupied']} truly "
            f"occupied, {r['free_reachable']} free cells connected to the near face)"
        )
        if dense:
            con.print(
                f"  dense ({r['dense_directions']} directions): {r['dense_checked']} cells "
                f"checked, {r['dense_probeable_more']} more probe-able, upper bound "
                f"{r['upper_probeable']} probe-able, {r['upper_blocked_at_best']} blocked at best"
            )
            for c in r["dense_cells"]:
                pairs = ", ".join(f"{k} {n}" for k, n in c["pairs"].items())
                how = f" at {c['how']}" if c["how"] else ""
                con.print(
                    f"  {tuple(c['cell'])} {c['truly']}: {c['verdict']}{how} ({pairs}) "
                    f"{c['detail']}",
                    markup=False,
                    highlight=False,
                )
