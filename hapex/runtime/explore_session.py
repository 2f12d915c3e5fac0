"""One ``hapex explore`` run: build the rig, step the explorer, keep the map safe, report.

The map is journaled cell by cell as it is learned (fsynced), so Ctrl-C, a crash or a kill
loses no classified cell: ``--resume`` reloads the journal and carries on.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console

from hapex import mapio
from hapex.config import ArmDriver, Profile
from hapex.core.grid import CellState, GridSpec
from hapex.core.kinematics import ArmModel
from hapex.core.map import ExplorationMap
from hapex.core.planners import make_planner
from hapex.core.reach import ReachMap, compute_reach
from hapex.core.world import load_world
from hapex.errors import UserError
from hapex.runtime.clock import RealClock
from hapex.runtime.direction_setup import direction_passes, probe_rule
from hapex.runtime.explore_summary import run_summary
from hapex.runtime.explorer import ExploreAborted, Explorer
from hapex.runtime.journal_writer import JournalWriter
from hapex.runtime.passes import Pass, explore_passes
from hapex.runtime.recording.recorder import RecorderSlot, start_recorder
from hapex.runtime.recording.recorder import summary_of as recording_summary
from hapex.runtime.run_files import audit_arm, build_run_rig, check_fast, export_run, save_run
from hapex.runtime.runlog import RunFolder, default_run_dir
from hapex.runtime.safety import (
    INTERRUPTED_EXIT_CODE,
    SignalGuard,
    force_stop,
    say_stderr,
)
from hapex.runtime.session import running, with_arm_override
from hapex.runtime.terrain_files import monitor_contact_points
from hapex.ui.live import EventLog, LiveView


@dataclass(frozen=True)
class ExploreRequest:
    profile: Profile
    shape: tuple[int, int, int]
    world: str
    planner: str
    seed: int = 0
    fast: bool = False
    out: Path | None = None
    resume: bool = False
    dry_run: bool = False
    arm: str = ""
    yes: bool = False
    blend: bool = True
    verbose: bool = False  # every deferred cell and contact on the terminal too
    record: bool = True  # write run.rrd (the Rerun recording)
    # The candidate directions with their reach tables, when the caller has built them for
    # this profile and grid already (``hapex bench explore``: once for the oracle and every run).
    passes: tuple[Pass, ...] | None = None


@dataclass(frozen=True)
class ExploreOutcome:
    """What a run returns: its summary (as ``--json`` prints it) and the map it learned."""

    summary: dict[str, Any]
    map: ExplorationMap | None
    run_dir: Path | None


def dry_run_plan(
    grid: GridSpec, reach: ReachMap, planner_name: str, seed: int, n: int = 8
) -> list[str]:
    """The first moves the planner would make if every probed cell were free."""
    planner = make_planner(planner_name, grid, seed)
    cells = ExplorationMap(grid)
    in_reach = frozenset(i for i in grid.indices() if reach.is_in_reach(i))
    cells.mark_out_of_reach(in_reach)
    entry = sorted((i for i in in_reach if i[2] == 0), key=lambda i: (i[1], i[0]))
    if not entry:
        return ["no cell of the nearest layer is in reach: nothing to explore"]
    current = entry[0]
    centre = np.round(grid.center_m(current), 3).tolist()
    lines = [f"enter {current} (centre {centre} m) from in front of the grid"]
    cells.classify(current, CellState.FREE)
    for _ in range(n - 1):
        step = planner.next_step(cells, current, in_reach)
        if step is None:
            break
        via = f" via {len(step.segments)} straight segment(s)" if step.is_transit else ""
        lines.append(f"probe {step.target} from {step.launch}{via}")
        cells.classify(step.target, CellState.FREE)
        current = step.target
    return lines


def run_explore(req: ExploreRequest, console: Console) -> dict[str, Any]:
    """The run's summary (see :func:`explore_outcome`)."""
    return explore_outcome(req, console).summary


def explore_outcome(req: ExploreRequest, console: Console) -> ExploreOutcome:
    profile = with_arm_override(req.profile, req.arm)
    grid = profile.grid.spec(req.shape)
    check_fast(profile, req.fast)
    planner = make_planner(req.planner, grid, req.seed)
    world = load_world(req.world)
    w0 = time.perf_counter()
    if req.passes:
        passes = list(req.passes)
        model, reach = passes[0].model, passes[0].reach
    else:
        model = ArmModel.from_profile(profile)
        reach = compute_reach(model, grid, np.asarray(profile.ready_rad))
        # Every candidate stick direction with its reach table, before anything moves.
        passes = direction_passes(profile, grid, model, reach)
    base_summary: dict[str, Any] = {
        "grid": list(grid.shape),
        "cell_size_m": grid.cell_size_m,
        "origin_m": list(grid.origin_m),
        "planner": req.planner,
        "seed": req.seed,
        "world": world.name,
        "profile": profile.name,
        # Outside the grid only the front is known free, unless the profile says the space
        # over the grid is too (probes of top-row cells from above).
        "above_known_free": profile.grid.above_known_free,
    }
    if req.dry_run:
        arm_report: dict[str, Any] = {}
        if profile.drivers.arm is not ArmDriver.MOCK:
            arm_report = _dry_run_hardware(profile, grid, model, console)
        plan = dry_run_plan(grid, reach, req.planner, req.seed)
        console.print(
            f"[bold]dry run[/]: nothing moves. {reach.in_reach_count} of "
            f"{grid.cell_count} cells in reach ({reach.fraction_in_reach:.0%})."
        )
        for line in plan:
            console.print("  " + line)
        dry = {
            **base_summary,
            **arm_report,
            "dry_run": True,
            "in_reach": reach.in_reach_count,
            "first_moves": plan,
            "map": None,
        }
        return ExploreOutcome(dry, None, None)

    clock, rig = build_run_rig(
        profile, world, grid, model, req.fast, req.seed,
        f"explore a {grid.format_shape()} grid", req.yes,
    )  # fmt: skip

    out = req.out or default_run_dir("explore")
    if (
        req.resume
        and not (Path(out) / mapio.MAP_FILE).exists()
        and not (Path(out) / mapio.JOURNAL_FILE).exists()
    ):
        raise UserError(f"nothing to resume in {out}: no map or journal there")
    # A corrupt map or journal is refused before the run folder is touched.
    cells = mapio.resume_map(Path(out), grid) if req.resume else ExplorationMap(grid)
    run = RunFolder(
        Path(out),
        "explore",
        profile,
        {k: str(v) for k, v in req.__dict__.items() if k != "profile"},
        exist_ok=req.resume,
    )
    if req.resume:
        run.log(f"resumed with {grid.cell_count - cells.unknown_count} classified cells")
    disk_journal = mapio.Journal(Path(out) / mapio.JOURNAL_FILE, grid)
    # On the real clock the fsyncs run on a writer thread, off the control loop's.
    journal = (
        disk_journal
        if clock.simulated
        else JournalWriter(disk_journal, lambda: getattr(clock, "scheduling", None))
    )
    name = f"explore {Path(out).name}"
    recorder = RecorderSlot(
        (lambda: start_recorder(Path(out), rig, grid, name, run.log, req.resume, cells))
        if req.record
        else None
    )
    record_cell = _both(journal.append, recorder.cell)
    view = LiveView(
        console, verbose=req.verbose, scheduling=lambda: getattr(clock, "scheduling", None)
    )
    event_log = EventLog(run.log)
    console.print(
        f"hapex explore: {grid.format_shape()} grid ({grid.cell_count} cells, {len(passes)} "
        f"pass(es)), {'simulated rig' if rig.sim is not None else profile.drivers.arm.value}, "
        f"world {world.name}; run folder {out}",
        highlight=False,
        soft_wrap=True,
    )
    explorer = Explorer(rig, grid, planner, reach, cells=cells)  # replaced by each pass
    guard = SignalGuard(rig.latch, clock.now_s, on_force_exit=lambda: force_stop(rig))
    stopped: str | None = None
    exit_code = 0

    result = None

    groups: list[int] = []

    def _track(e: Explorer) -> None:
        nonlocal explorer
        explorer = e
        groups.append(1)

    async def main() -> None:
        nonlocal stopped, exit_code
        guard.install()
        try:
            recorder.open()
            async with running(rig):
                t_run0_s = clock.now_s()
                w_run0_s = time.perf_counter()
                try:
                    nonlocal result
                    result = await explore_passes(
                        rig,
                        grid,
                        lambda: make_planner(req.planner, grid, req.seed),
                        passes,
                        cells,
                        record_cell,
                        _both(view.update, event_log),
                        req.blend,
                        on_explorer=_track,
                        rule=probe_rule(profile),
                    )
                    # The whole run: the merged explorers' times leave out leaving the grid,
                    # the turns between directions and the probes of what each left.
                    result.sim_time_s = clock.now_s() - t_run0_s
                    result.wall_time_s = time.perf_counter() - w_run0_s
                except ExploreAborted as e:
                    # The explorer records its time only when it finishes the map.
                    explorer.result.sim_time_s = clock.now_s() - t_run0_s
                    explorer.result.wall_time_s = time.perf_counter() - w_run0_s
                    stopped = f"{e.reason.value}: {e.detail}"
                    exit_code = INTERRUPTED_EXIT_CODE if guard.interrupted else 4
                    run.log(f"stopped: {stopped}")
        finally:
            guard.uninstall()

    with guard.protect():
        try:
            with view:
                clock.run(main())
        except BaseException as e:
            run.log(f"failed: {type(e).__name__}: {e}")
            raise
        finally:
            journal.close()
            save_run(
                Path(out), explorer.map, run, rig,
                (result if result is not None else explorer.result).contact_records,
            )  # fmt: skip
            recorder.close()
        tips = monitor_contact_points(rig)
        terrain = export_run(
            Path(out), explorer.map, (c.tip_m for c in tips), tips, profile.tool.stick_radius_m
        )
        r = result if result is not None else explorer.result
        summary = run_summary(base_summary, r, explorer, rig, w0, out, stopped, exit_code)
        summary["terrain"] = terrain
        summary["passes"] = len(passes)  # candidate stick directions
        summary["direction_groups"] = len(groups)  # groups of probes, one direction each
        summary.update(recording_summary(recorder.recorder))
        summary["speedup"] = (
            r.sim_time_s / r.wall_time_s if req.fast and r.wall_time_s > 0 else None
        )
        summary["time_budget_s"] = 1.3 * r.grid_path_m / profile.motion.probe_speed_mps
        # Ground truth (simulated rig only): the arm itself never touched a world box.
        summary.update(audit_arm(rig, model, world, run))
        run.write_summary({**summary, "refusal_details": r.refusals})
        run.log("finished" if not stopped else f"saved after stop: {stopped}")
        run.close()
    if guard.interrupted and stopped:
        say_stderr(
            f"hapex: arm stopped; run saved in {out} "
            f"({explorer.map.grid.cell_count - explorer.map.unknown_count} cells classified); "
            f"continue with --resume --out {out}"
        )
    return ExploreOutcome(summary, explorer.map, Path(out))


def _both(*fns: Callable[[Any], None]) -> Callable[[Any], None]:
    def call(x: Any) -> None:
        for f in fns:
            f(x)

    return call


def _dry_run_hardware(
    profile: Profile, grid: GridSpec, model: ArmModel, console: Console
) -> dict[str, Any]:
    """Start the real rig with its arm behind :class:`DryRunArm` (connect and read only; every
    command that would move it is withheld in the driver) and report where the arm is."""
    from hapex.runtime.hardware import build_hardware_rig

    clock = RealClock()
    rig = build_hardware_rig(profile, clock, grid, model, dry_run=True)
    report: dict[str, Any] = {}

    async def read() -> None:
        async with running(rig):
            q = np.asarray(rig.executor.measured_q())
            report["arm_joints_deg"] = np.round(np.degrees(q), 2).tolist()
            report["tip_m"] = np.round(rig.executor.tip_m(q), 4).tolist()

    clock.run(read())
    withheld = getattr(rig.arm, "withheld", [])
    report["withheld_commands"] = len(withheld)
    console.print(
        f"[bold]dry run[/] on {profile.drivers.arm.value}: arm at joints "
        f"{report['arm_joints_deg']} deg, stick tip at {report['tip_m']} m; "
        f"{len(withheld)} motion command(s) withheld by the driver"
    )
    return report
