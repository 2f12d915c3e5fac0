"""``hapex bench``: benchmarks. ``hapex bench coverage`` runs the planners on the grid alone.

The sub-app object is :data:`bench_app`; other benchmarks (``bench control``) add their own
command to it with ``@bench_app.command("control")`` in their module.

``bench coverage`` reproduces the seed thesis's Table 6.1 set-ups by default (section 6.2):
*2D* is one 10x10 layer, the second-nearest layer of the benchmark world (the grid's layer
``d = 1``), *3D* is 10x10x5; each in the empty and the benchmark world, on the thesis geometry
(10 cm cells, first layer at x = 0.5 m, bottom at z = 0.1 m, centred). Cost model and lower
bound: :mod:`hapex.core.coverage_sim`.
"""

from __future__ import annotations

import json
import statistics
from dataclasses import dataclass
from typing import Annotated

import typer

from hapex.config import GridConfig, available_profiles, load_profile
from hapex.core.coverage_sim import CoverageResult, random_world, simulate
from hapex.core.grid import GridSpec, parse_grid
from hapex.core.planners import PLANNERS, make_planner
from hapex.core.world import World, load_world
from hapex.errors import UserError

bench_app = typer.Typer(
    name="bench",
    help=(
        "Benchmarks: planners on the grid, the control loop, full-rig explores, the oracle,"
        " the DAQ, faults, tactile requests, real time."
    ),
    no_args_is_help=True,
)

THESIS_PROFILE = "thesis"
#: The thesis geometry (section 5.1), used when profiles/thesis.toml is not there.
THESIS_GRID = GridConfig(cell_size_m=0.10, first_layer_x_m=0.50, bottom_z_m=0.10, center_y_m=0.0)
#: The thesis's worlds on its own geometry: free space and the section 6.1 benchmark.
THESIS_WORLDS = ("empty", "thesis-benchmark")
_BENCHMARK_NAMES = ("benchmark", "thesis-benchmark")
DEFAULT_PLANNERS = ("compact", "neural", "random", "sweep")

#: The seed thesis's Table 6.1 (and section 6.2.1 for the random mean over five trials), m.
THESIS_PATH_M: dict[tuple[str, str, str], float] = {
    ("compact", "2D", "empty"): 9.9,
    ("compact", "2D", "benchmark"): 12.5,
    ("compact", "3D", "empty"): 49.9,
    ("compact", "3D", "benchmark"): 56.3,
    ("neural", "2D", "empty"): 11.1,
    ("neural", "2D", "benchmark"): 11.75,
    ("neural", "3D", "empty"): 55.2,
    ("neural", "3D", "benchmark"): 57.0,
    ("random", "2D", "empty"): 11.7,
    ("random", "2D", "benchmark"): 12.8,
}


@dataclass(frozen=True)
class Setup:
    name: str
    grid: GridSpec


def thesis_setups(geometry: GridConfig) -> list[Setup]:
    """Table 6.1: 2D = the layer d = 1 of a 10x10 grid alone; 3D = 10x10x5."""
    s = geometry.cell_size_m
    two_d = GridSpec.placed(
        (10, 10, 1), s, geometry.first_layer_x_m + s, geometry.bottom_z_m, geometry.center_y_m
    )
    return [Setup("2D", two_d), Setup("3D", geometry.spec((10, 10, 5)))]


def _geometry(profile: str | None) -> tuple[GridConfig, str, tuple[str, ...]]:
    """Grid geometry, its label, and the default worlds for it."""
    if profile is not None:
        p = load_profile(profile)
        return p.grid, p.name, ("empty", p.world)
    if THESIS_PROFILE in available_profiles():
        return load_profile(THESIS_PROFILE).grid, THESIS_PROFILE, THESIS_WORLDS
    return THESIS_GRID, "thesis geometry", THESIS_WORLDS


def thesis_figure(planner: str, setup: str, world: str) -> float | None:
    """The thesis's path length for this run, when Table 6.1 has one."""
    kind = "benchmark" if world in _BENCHMARK_NAMES else world
    return THESIS_PATH_M.get((planner, setup, kind))


def _seeds(planner: str, seed: int, trials: int) -> list[int]:
    if PLANNERS[planner].uses_seed:
        return [seed + k for k in range(trials)]
    return [seed]


def run_coverage(
    setups: list[Setup], worlds: list[World], planners: list[str], seed: int, trials: int
) -> list[tuple[Setup, CoverageResult]]:
    out = []
    for setup in setups:
        for world in worlds:
            for name in planners:
                for s in _seeds(name, seed, trials):
                    result = simulate(make_planner(name, setup.grid, s), world, setup.grid)
                    out.append((setup, result))
    return out


def _record(setup: Setup, r: CoverageResult) -> dict[str, object]:
    rec: dict[str, object] = {"setup": setup.name}
    rec.update(r.summary())
    rec["thesis_m"] = thesis_figure(r.planner, setup.name, r.world)
    return rec


def _table(runs: list[tuple[Setup, CoverageResult]], geometry_name: str, seed: int) -> None:
    from rich import box
    from rich.console import Console
    from rich.table import Table

    table = Table(
        title=f"Coverage on the grid alone ({geometry_name}; first seed {seed})",
        caption="path, bound: means over the runs; over: mean of each run's path above its bound",
        box=box.SIMPLE,
        pad_edge=False,
    )
    for col in ("set-up", "world", "planner", "runs", "path m", "min-max", "bound m",
                "over", "bumps", "transits", "thesis m"):  # fmt: skip
        table.add_column(col, justify="left" if col in ("set-up", "world", "planner") else "right")
    groups: dict[tuple[str, str, str, str], list[CoverageResult]] = {}
    for setup, r in runs:
        world_key = "random worlds" if r.world.startswith("random-") else r.world
        groups.setdefault((setup.name, r.grid.format_shape(), world_key, r.planner), []).append(r)
    for (setup_name, shape, world, planner), rs in groups.items():
        paths = [r.grid_path_m for r in rs]
        mean = statistics.mean(paths)
        lb = statistics.mean(r.lower_bound_m for r in rs)
        over = [r.grid_path_m / r.lower_bound_m - 1.0 for r in rs if r.lower_bound_m > 0]
        thesis = thesis_figure(planner, setup_name, world)
        table.add_row(
            shape if setup_name == "custom" else f"{setup_name} {shape}",
            world,
            planner,
            str(len(rs)),
            f"{mean:.2f}",
            f"{min(paths):.1f}-{max(paths):.1f}" if len(rs) > 1 else "",
            f"{lb:.1f}",
            f"{100.0 * statistics.mean(over):+.1f}%" if over else "",
            f"{statistics.mean(r.bumps for r in rs):.0f}",
            f"{statistics.mean(r.transits for r in rs):.3g}",
            "" if thesis is None else f"{thesis:g}",
        )
    console = Console()
    if not console.is_terminal:
        console = Console(width=120)  # a file or a pipe: do not squeeze the columns
    console.print(table)


@bench_app.command("coverage")
def coverage(
    grid: Annotated[
        str | None,
        typer.Option("--grid", help="WxHxD cells; default: the thesis's 2D and 3D set-ups."),
    ] = None,
    world: Annotated[
        list[str] | None,
        typer.Option(
            "--world",
            help="World name or TOML path (repeatable); default: empty and the benchmark.",
        ),
    ] = None,
    planner: Annotated[
        list[str] | None,
        typer.Option("--planner", help=f"Planner (repeatable): {', '.join(PLANNERS)}."),
    ] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the first trial.")] = 0,
    trials: Annotated[
        int,
        typer.Option(
            "--trials", help="Runs (seeds seed, seed+1, ...) of planners that use the seed."
        ),
    ] = 5,
    start_layer: Annotated[
        int,
        typer.Option(
            "--start-layer",
            help="With --grid: place the grid this many layers further from the robot.",
        ),
    ] = 0,
    profile: Annotated[
        str | None,
        typer.Option("--profile", help="Profile for the grid geometry (default: thesis)."),
    ] = None,
    random_worlds: Annotated[
        int,
        typer.Option(
            "--random-worlds",
            help="Also run N seeded random box worlds (random-<seed>, seeds from --seed).",
        ),
    ] = 0,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON list.")] = False,
) -> None:
    """Run the coverage planners on the grid alone (no arm; the thesis's section 6.2)."""
    if trials < 1:
        raise UserError("--trials must be at least 1")
    if start_layer < 0:
        raise UserError("--start-layer must not be negative")
    if random_worlds < 0:
        raise UserError("--random-worlds must not be negative")
    planners = list(planner or DEFAULT_PLANNERS)
    for name in planners:
        if name not in PLANNERS:
            raise UserError(f"unknown planner {name!r} (available: {', '.join(PLANNERS)})")
    geometry, geometry_name, default_worlds = _geometry(profile)
    if grid is None:
        if start_layer:
            raise UserError("--start-layer needs --grid")
        setups = thesis_setups(geometry)
    else:
        shape = parse_grid(grid)
        s = geometry.cell_size_m
        spec = GridSpec.placed(
            shape,
            s,
            geometry.first_layer_x_m + start_layer * s,
            geometry.bottom_z_m,
            geometry.center_y_m,
        )
        setups = [Setup("custom", spec)]
    worlds = [load_world(w) for w in (world or default_worlds)]
    runs = run_coverage(setups, worlds, planners, seed, trials)
    for setup in setups:
        randoms = [random_world(setup.grid, seed + k) for k in range(random_worlds)]
        runs += run_coverage([setup], randoms, planners, seed, trials)
    if as_json:
        print(json.dumps([_record(setup, r) for setup, r in runs]))
    else:
        _table(runs, geometry_name, seed)


def register(app: typer.Typer) -> None:
    import hapex.cli.bench_control  # noqa: F401  (adds `bench control` to bench_app)
    import hapex.cli.bench_daq  # noqa: F401  (adds `bench daq`)
    import hapex.cli.bench_explore  # noqa: F401  (adds `bench explore`)
    import hapex.cli.bench_faults  # noqa: F401  (adds `bench faults`)
    import hapex.cli.bench_probe  # noqa: F401  (adds `bench probe`)
    import hapex.cli.bench_realtime  # noqa: F401  (adds `bench realtime`)

    app.add_typer(bench_app, name="bench")
