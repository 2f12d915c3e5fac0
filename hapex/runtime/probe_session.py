"""One ``hapex probe`` run: build the rig, answer the requests in a good order, keep the map, the
contact points and the terrain, report.

The map is journaled cell by cell as it is learned (fsynced), as ``hapex explore`` does. A run
may start from an earlier map (``--map``): what it knows costs nothing again.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console

from hapex import mapio
from hapex.config import Profile
from hapex.core.descent import ProbeReason, descent_candidates
from hapex.core.kinematics import ArmModel
from hapex.core.map import Classification, ExplorationMap
from hapex.core.reach import compute_reach
from hapex.core.request_order import order_requests
from hapex.core.world import load_world
from hapex.errors import UserError
from hapex.runtime.contact_figures import CONTACTS_FILE
from hapex.runtime.direction_setup import direction_passes
from hapex.runtime.explorer import ExploreAborted
from hapex.runtime.journal_writer import JournalWriter
from hapex.runtime.probe_directions import DirectionalProber
from hapex.runtime.prober import ProbeAnswer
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
from hapex.runtime.terrain_files import CONTACT_POINTS_FILE
from hapex.ui.live import LiveView


@dataclass(frozen=True)
class ProbeRequest:
    profile: Profile
    shape: tuple[int, int, int]
    world: str
    points: tuple[tuple[float, float], ...]
    fast: bool = False
    out: Path | None = None
    map_path: Path | None = None
    dry_run: bool = False
    arm: str = ""
    yes: bool = False
    lookahead_levels: int = 2
    seed: int = 0
    record: bool = True  # write run.rrd (the Rerun recording)


def check_points(req: ProbeRequest, profile: Profile) -> None:
    grid = profile.grid.spec(req.shape)
    if not req.points:
        raise UserError("nothing to probe: give --at X,Y (repeatable) or --at-file FILE")
    ox, oy, _ = grid.origin_m
    s = grid.cell_size_m
    w_n, _, d_n = grid.shape
    for x, y in req.points:
        if not (ox <= x < ox + d_n * s and oy <= y < oy + w_n * s):
            raise UserError(
                f"--at {x},{y} is outside the grid's footprint: x {ox:.3f}..{ox + d_n * s:.3f} m, "
                f"y {oy:.3f}..{oy + w_n * s:.3f} m"
            )


def run_probe(req: ProbeRequest, console: Console) -> dict[str, Any]:
    profile = with_arm_override(req.profile, req.arm)
    grid = profile.grid.spec(req.shape)
    check_fast(profile, req.fast)
    check_points(req, profile)
    start_map: ExplorationMap | None = None
    if req.map_path is not None:
        start_map = mapio.load_map(req.map_path)
        if not mapio._same_grid(start_map.grid, grid):
            raise UserError(
                f"map {req.map_path} is for {mapio._describe(start_map.grid)}, not "
                f"{mapio._describe(grid)} (give --grid and --profile of that run)"
            )
    world = load_world(req.world)
    model = ArmModel.from_profile(profile)
    w0 = time.perf_counter()
    reach = compute_reach(model, grid, np.asarray(profile.ready_rad))
    order = order_requests(grid, list(req.points))
    # Every candidate stick direction with its reach table, before anything moves: each
    # request descends at the direction its descent needs least at.
    passes = direction_passes(profile, grid, model, reach)
    base: dict[str, Any] = {
        "grid": list(grid.shape),
        "grid_cells": grid.cell_count,
        "cell_size_m": grid.cell_size_m,
        "origin_m": list(grid.origin_m),
        "world": world.name,
        "profile": profile.name,
        "order": order,
        "start_map": str(req.map_path) if req.map_path else None,
        "passes": len(passes),  # candidate stick directions
    }
    if req.dry_run:
        return _dry_run(req, base, grid, reach, order, console)
    clock, rig = build_run_rig(
        profile, world, grid, model, req.fast, req.seed,
        f"probe {len(req.points)} point(s)", req.yes,
    )  # fmt: skip
    out = Path(req.out or default_run_dir("probe"))
    cells = start_map if start_map is not None else ExplorationMap(grid)
    known0 = grid.cell_count - cells.unknown_count
    args = {k: str(v) for k, v in req.__dict__.items() if k != "profile"}
    run = RunFolder(out, "probe", profile, args)
    disk_journal = mapio.Journal(out / mapio.JOURNAL_FILE, grid)
    disk_journal.extend(ch for ch in cells.history())
    # On the real clock the fsyncs run on a writer thread, off the control loop's (as explore).
    journal = (
        disk_journal
        if clock.simulated
        else JournalWriter(disk_journal, lambda: getattr(clock, "scheduling", None))
    )
    recorder = RecorderSlot(
        (lambda: start_recorder(out, rig, grid, f"probe {out.name}", run.log, False, cells))
        if req.record
        else None
    )

    def record_cell(change: Classification) -> None:
        journal.append(change)
        recorder.cell(change)

    view = LiveView(console, scheduling=lambda: getattr(clock, "scheduling", None))
    prober = DirectionalProber(
        rig, grid, passes, cells, journal=record_cell, observer=view.update,
        lookahead_levels=req.lookahead_levels,
    )  # fmt: skip
    guard = SignalGuard(rig.latch, clock.now_s, on_force_exit=lambda: force_stop(rig))
    answers: dict[int, ProbeAnswer] = {}
    stopped: str | None = None
    exit_code = 0

    async def main() -> None:
        nonlocal stopped, exit_code
        guard.install()
        try:
            recorder.open()
            async with running(rig):
                prober.probers[0]._apply_resumed_scene()
                try:
                    for i in order:
                        ans = await prober.answer(req.points[i], i)
                        answers[i] = ans
                        run.log(f"request {i} at {req.points[i]}: {_line(ans)}")
                except ExploreAborted as e:
                    stopped = f"{e.reason.value}: {e.detail}"
                    exit_code = INTERRUPTED_EXIT_CODE if guard.interrupted else 4
                    run.log(f"stopped: {stopped}")
                finally:
                    rig.pacer.zero(clock.now_s())
        finally:
            guard.uninstall()

    t_sim0 = clock.now_s()
    with guard.protect():
        try:
            with view:
                clock.run(main())
        except BaseException as e:
            run.log(f"failed: {type(e).__name__}: {e}")
            raise
        finally:
            journal.close()
            result = prober.result
            save_run(out, cells, run, rig, result.contact_records)
            recorder.close()
        points = prober.contact_points
        terrain = export_run(out, cells, (c.tip_m for c in points), points, prober.tip_radius_m)
        for i in order:
            if i not in answers:
                answers[i] = ProbeAnswer(req.points[i], None, ProbeReason.STOPPED, stopped or "")
        listed = [answers[i].to_dict() for i in range(len(req.points))]
        summary: dict[str, Any] = {
            **base,
            "answers": listed,
            "cells_explored": grid.cell_count - cells.unknown_count - known0,
            "cells": cells.counts_by_name(),
            "contacts": len(prober.contact_points),
            "contacts_outside_target": result.contacts_outside_target,
            # Cells held free that the stick touched something in during a transit (each in
            # map.json and the journal with what it was and why: hapex.runtime.transit_touch).
            "corrections": len(cells.corrections()),
            "max_overtravel_m": result.max_overtravel_m,
            "tool_turns": prober.turns,
            "tool_path_m": rig.executor.tool_path_m,
            "arm_stops": rig.executor.moves_run,
            "sim_time_s": clock.now_s() - t_sim0,
            "wall_time_s": time.perf_counter() - w0,
            "terrain": terrain,
            "map": str(out / mapio.MAP_FILE),
            "terrain_file": terrain["file"],
            "contact_points_file": str(out / CONTACT_POINTS_FILE),
            "contacts_file": str(out / CONTACTS_FILE),
            "run_dir": str(out),
            "stopped": stopped,
            "exit_code": exit_code,
            **recording_summary(recorder.recorder),
        }
        if len(req.points) == 1:
            one = listed[0]
            summary = {
                "at_m": one["at_m"],
                "elevation_m": one["elevation_m"],
                "reason": one["reason"],
                # where the descent went down (the point moved into a column near its edge)
                "line_m": one["line_m"],
                **summary,
            }
        summary.update(audit_arm(rig, model, world, run))
        run.write_summary({**summary, "refusal_details": result.refusals})
        run.log("finished" if not stopped else f"saved after stop: {stopped}")
        run.close()
    if guard.interrupted and stopped:
        say_stderr(f"hapex: arm stopped; run saved in {out}")
    return summary


def _line(a: ProbeAnswer) -> str:
    z = f"{a.elevation_m:.4f} m" if a.elevation_m is not None else "none"
    return f"elevation {z} ({a.reason.value}) {a.detail}; {a.cells_explored} cells explored"


def _dry_run(
    req: ProbeRequest,
    base: dict[str, Any],
    grid: Any,
    reach: Any,
    order: list[int],
    console: Console,
) -> dict[str, Any]:
    """What each request would descend through; nothing moves."""
    in_reach = frozenset(i for i in grid.indices() if reach.is_in_reach(i))
    plans: list[dict[str, Any]] = []
    console.print(f"[bold]dry run[/]: nothing moves. {len(req.points)} request(s), in this order:")
    for i in order:
        cands = descent_candidates(grid, req.points[i], in_reach, req.profile.tool.stick_radius_m)
        if not cands:
            line = f"  {req.points[i]}: no column in reach"
            plans.append({"at_m": list(req.points[i]), "column": None})
        else:
            c = cands[0]
            levels = c.levels(in_reach)
            xy = tuple(round(v, 4) for v in c.line_m)
            line = (
                f"  {req.points[i]}: column {c.column}, the tip down the line {xy} "
                f"from the lowest free start among {len(levels)} levels in reach"
            )
            plans.append({"at_m": list(req.points[i]), "column": list(c.column),
                          "line_m": list(c.line_m), "levels_in_reach": len(levels)})  # fmt: skip
        console.print(line)
    return {**base, "dry_run": True, "plans": plans, "map": None}
