"""``hapex bench realtime``: a real-clock explore of a small grid while busy processes load the
machine, reporting what the control loop achieved: step lateness and compute, late stops, the
Kinova pacing figures where a pacing thread ran, and whether the run finished.

The busy processes are plain Python loops (``while True: pass``) that the benchmark starts
before the run and ends after it, by their process ids.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from rich.console import Console

from hapex.config import Profile

BUSY_CODE = "while True:\n    pass\n"


@contextmanager
def busy_processes(n: int) -> Iterator[list[int]]:
    """``n`` CPU-bound Python processes for the duration of the block (ended after it)."""
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", BUSY_CODE],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        for _ in range(max(0, n))
    ]
    try:
        time.sleep(0.2 if procs else 0.0)  # let them get going
        yield [p.pid for p in procs]
    finally:
        for p in procs:
            p.kill()
        for p in procs:
            p.wait()


def run_realtime(
    profile: Profile,
    shape: tuple[int, int, int] = (3, 2, 1),
    busy: int = 1,
    world: str = "",
    planner: str = "sweep",
    seed: int = 0,
    out: Path | None = None,
) -> dict[str, Any]:
    """One real-clock explore with ``busy`` background processes; the run's own figures."""
    from hapex.runtime.explore_session import ExploreRequest, run_explore

    quiet = Console(stderr=True, quiet=True)
    with tempfile.TemporaryDirectory() as tmp:
        req = ExploreRequest(
            profile=profile,
            shape=shape,
            world=world or profile.world,
            planner=planner,
            seed=seed,
            fast=False,
            out=out or Path(tmp) / "run",
            yes=True,
        )
        load_before = os.getloadavg()[0]
        with busy_processes(busy):
            s = run_explore(req, quiet)
        load_after = os.getloadavg()[0]
    return {
        "grid": list(shape),
        "busy_processes": busy,
        "world": s["world"],
        "planner": planner,
        "seed": seed,
        "completed": s["stopped"] is None and s["exit_code"] == 0,
        "stopped": s["stopped"],
        "cells": s["cells"],
        "loop_lateness_s": s["loop_lateness_s"],
        "loop_compute_s": s["loop_compute_s"],
        "late_stops": s["late_stops"],
        "late_steps": s["late_steps"],
        "late_holds": s["late_holds"],
        "scheduling": s["scheduling"],
        "sim_time_s": s["sim_time_s"],
        "wall_time_s": s["wall_time_s"],
        "load_average_1min": [round(load_before, 2), round(load_after, 2)],
        "machine": {"python": platform.python_version(), "cores": os.cpu_count() or 0},
    }
