"""Worlds whose boxes ignore the cells (a benchmark, not a test: pytest collects nothing here).

Real obstacles never line up with the grid, so a cell held free (the tip reached its centre)
can hold a sliver of a box no probe line crossed, and transits, the arm and the tool can meet
it. The runner draws worlds from a seed on the ``sim`` profile's grid (cells 6 cm, near face
0.60 m, bottom -0.10 m, centred): one to four obstacles, each a box standing on the floor, a
thin post, an overhanging slab or a thin wall, placed and sized at random with nothing in the
near layer's front 7 cm. Each world runs ``hapex bench explore --world FILE --grid G --json``
(the whole rig on the SimClock, the oracle, the ground-truth audits) and prints what a real-arm
user needs to know: exit code and stop, cells against the truth and how far a box reaches into
each (``against_truth_reach_m``: under half a cell is a sliver), arm-world contacts, transit
touches, overtravel and the peak lateral force, completeness against the oracle.

    .venv/bin/python tests/unaligned_family.py --grid 5x5x4 --seeds 1 2 3 [--keep DIR]

Seeds 1-24 were drawn and run in the ninth session (BENCHMARKS 3a): 1-12 on 5x5x4 and 13-24 on
6x6x4. Seeds 25-30 were named in the eleventh session, before any of them was drawn or run
(5x5x4). About 10-40 s of CPU a world.
"""

from __future__ import annotations

import argparse
import json
import random
import subprocess
import sys
import tempfile
from pathlib import Path

CELL_M, NEAR_X_M, BOTTOM_Z_M = 0.06, 0.60, -0.10


def drawn_world(seed: int, shape: tuple[int, int, int]) -> str:
    """The world of ``seed`` for a grid of ``shape`` (w, h, d), as TOML."""
    w, h, d = shape
    rnd = random.Random(seed)
    x0, x1 = NEAR_X_M, NEAR_X_M + CELL_M * d
    y0, y1 = -CELL_M * w / 2, CELL_M * w / 2
    z0, z1 = BOTTOM_Z_M, BOTTOM_Z_M + CELL_M * h
    out = [f'name = "unaligned-{seed}"']
    for k in range(rnd.randint(1, 4)):
        kind = rnd.choice(["box", "post", "slab", "wall"])
        if kind == "box":
            sx, sy = rnd.uniform(0.04, 0.12), rnd.uniform(0.04, 0.14)
            top, bot = rnd.uniform(z0 + 0.02, z1 - 0.02), -0.40
        elif kind == "post":
            sx = sy = rnd.uniform(0.015, 0.04)
            top, bot = rnd.uniform(z0 + 0.05, z1 + 0.1), -0.40
        elif kind == "slab":  # an overhang
            sx, sy = rnd.uniform(0.06, 0.16), rnd.uniform(0.06, 0.2)
            bot = rnd.uniform(z0 + 0.06, z1 - 0.03)
            top = bot + rnd.uniform(0.01, 0.04)
        else:
            sx, sy = rnd.uniform(0.01, 0.03), rnd.uniform(0.08, 0.25)
            top, bot = rnd.uniform(z0 + 0.03, z1), -0.40
        cx = rnd.uniform(x0 + 0.07 + sx / 2, x1 - sx / 2)  # the near layer's front stays clear
        cy = rnd.uniform(y0, y1)
        out += [
            "[[box]]",
            f'name = "{kind}{k}"',
            f"min_m = [{cx - sx / 2:.4f}, {cy - sy / 2:.4f}, {bot:.4f}]",
            f"max_m = [{cx + sx / 2:.4f}, {cy + sy / 2:.4f}, {top:.4f}]",
        ]
    return "\n".join(out) + "\n"


def run(seed: int, grid: str, folder: Path) -> dict:  # type: ignore[type-arg]
    shape = tuple(int(v) for v in grid.split("x"))
    path = folder / f"unaligned-{seed}.toml"
    path.write_text(drawn_world(seed, shape))  # type: ignore[arg-type]
    hapex = Path(sys.executable).with_name("hapex")
    got = subprocess.run(
        [str(hapex), "bench", "explore", "--world", str(path), "--grid", grid,
         "--planner", "sweep", "--json"],
        capture_output=True, text=True,
    )  # fmt: skip
    if got.returncode != 0:
        return {"seed": seed, "error": got.stderr.strip().splitlines()[-1:]}
    d = json.loads(got.stdout.strip().splitlines()[-1])[0]
    reach = d.get("against_truth_reach_m") or [0.0]
    return {
        "seed": seed,
        "grid": grid,
        "cells": d["cells"],
        "exit_code": d["exit_code"],
        "stopped": d["stopped"],
        "against_truth": len(d["against_truth"]),
        "max_reach_m": max(reach),
        "arm_world_contacts": d["arm_world_contacts"],
        "transit_touches": d["contacts_outside_target"],
        "max_overtravel_m": d["max_overtravel_m"],
        "max_contact_lateral_n": d["max_contact_lateral_n"],
        "completeness": d["completeness"],
        "missed": d["missed_cells"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid", default="5x5x4")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--keep", type=Path, help="write the worlds here (default: a temp folder)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        for s in args.seeds:
            print(json.dumps(run(s, args.grid, folder)), flush=True)


if __name__ == "__main__":
    main()
