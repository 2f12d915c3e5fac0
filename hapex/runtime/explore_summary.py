"""The summary of one ``hapex explore`` run (summary.json and the ``--json`` line): the map's
counts, the motion and contact figures, the loop's timing and the Kinova pacing thread's."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from hapex import mapio
from hapex.runtime.contact_figures import summary_keys as contact_summary
from hapex.runtime.explorer import Explorer, ExploreResult
from hapex.runtime.rig import Rig


def run_summary(
    base_summary: dict[str, Any],
    r: ExploreResult,
    explorer: Explorer,
    rig: Rig,
    w0: float,
    out: Path,
    stopped: str | None,
    exit_code: int,
) -> dict[str, Any]:
    return {
        **base_summary,
        "cells": explorer.map.counts_by_name(),
        "moves": r.moves + r.bumps,
        "free_moves": r.moves,
        "bumps": r.bumps,
        "transits": r.transits,
        "arm_stops": rig.executor.moves_run,  # straight moves, each ending at rest
        "grid_path_m": r.grid_path_m,  # the lines flown (ExploreResult.grid_path_m)
        "grid_cell_path_m": r.grid_cell_path_m,  # the planner's path in cells
        "tool_path_m": rig.executor.tool_path_m,
        "contacts": r.contacts,
        "contacts_outside_target": r.contacts_outside_target,
        # Probes with the stick let through unknown cells, and their contacts: placed in the
        # one opened cell the stick overlapped, kept as a candidate set (later placed when all
        # but one were found free; still open at the end), placed nowhere.
        "through_probes": r.through_probes,
        "through_contacts": r.through_contacts,
        "through_placed": r.through_placed,
        "through_candidate_sets": r.through_candidate_sets,
        "candidates_placed_later": r.candidates_placed_later,
        "candidate_sets_open": len(explorer.map.open_candidates()),
        "through_unplaced": r.through_unplaced,
        # The last check before the last word (hapex.runtime.final_check): probes still
        # possible on the final map, the cells they classified, its simulated time.
        "final_possible": r.final_possible,
        "final_learned": r.final_learned,
        "final_time_s": r.final_time_s,
        # Cells held free that the stick touched something in during a transit (each in
        # map.json and the journal with what it was and why: hapex.runtime.transit_touch).
        "corrections": len(explorer.map.corrections()),
        "max_overtravel_m": r.max_overtravel_m,
        **contact_summary(r.contact_records, simulated=rig.sim is not None),
        "sim_time_s": r.sim_time_s,
        "wall_time_s": time.perf_counter() - w0,
        "loop_wall_time_s": r.wall_time_s,  # the exploration itself (no set-up, no saving)
        "deferred_retries": r.deferred_retries,
        "settles": r.settles,
        "firmware_truncated_cycles": rig.sim.mock.truncated_cycles if rig.sim else None,
        "firmware_truncated_moving_cycles": (
            rig.sim.mock.truncated_moving_cycles if rig.sim else None
        ),
        "refusals": len(r.refusals),
        # Re-tares at rest after the tool turned (no calibration file): the lateral bias the
        # previous offset left at each new orientation, N, before it was removed.
        "retares": [
            {"turn_deg": round(t.turn_deg, 1), "lateral_bias_before_n": t.lateral_bias_before_n}
            for t in rig.tares
        ],
        # Every control step's start lateness and compute time (s; zero lateness on the
        # simulated clock, which waits for computation).
        **rig.executor.timing.summary(),
        # Steps that started too late: each braked the arm, and the move was re-planned.
        "late_stops": rig.executor.late_stops,
        # Each of them: when (the run's clock, s) and how late it started (s).
        "late_steps": [{"t_s": t, "late_s": late} for t, late in rig.executor.late.stops],
        # Holds at rest after repeated lateness (motion/late.py): when, how long, the latest
        # tick while holding, and whether the loop kept time again (else the run stopped).
        "late_holds": [
            {"t_s": h.t_s, "held_s": h.held_s, "worst_late_s": h.worst_late_s, "quiet": h.quiet}
            for h in rig.executor.late.holds
        ],
        "scheduling": scheduling(rig),
        **pacing(rig),
        "map": str(Path(out) / mapio.MAP_FILE),
        "run_dir": str(out),
        "stopped": stopped,
        "exit_code": exit_code,
    }


def pacing(rig: Rig) -> dict[str, Any]:
    """The Kinova pacing thread's figures (hardware only: the simulated rig paces on its clock)."""
    th = rig.pacing_thread
    if th is None:
        return {}
    st = th.stats()
    return {
        "pacing_missed_cycles": st.missed_cycles,
        "pacing_period_error_p99_s": st.period_error_p99_s,
        "pacing_period_error_max_s": st.period_error_max_s,
        "pacing_scheduling": th.scheduling,
        "pacing_engine": getattr(th, "engine", "Python thread"),
    }


def scheduling(rig: Rig) -> str | None:
    """The control loop thread's scheduling policy on the real clock (None when simulated):
    a real-time one is held only while the arm moves (hapex.runtime.motion.moving)."""
    got = getattr(rig.clock, "scheduling", None)
    if got is None:
        return None
    return got.describe() + (" while moving" if got.realtime else "")
