"""The obstacle-world family of BENCHMARKS 3a (issue 10) and its runner: a benchmark, not a test
(pytest collects no ``test_*`` here; ``make test`` never runs it).

Two sets of worlds, each of the five kinds the issue names (overhang, table, wall-gap, pillars,
clutter), every box inside its grid or below its floor (the space around the grid is free, as
``[grid] above_known_free`` takes it):

- ``seen``: the five 4x3x3 worlds of tests/test_obstacle_worlds.py and three hand-made variants
  of each kind (5x3x3 from 0.66 m, 4x4x3 from 0.64 m, 4x3x4 from 0.62 m), rebuilt in the
  seventh session from the sixth session's description of them (its script was lost).
- ``new``: worlds drawn by :func:`drawn_world` from a seed (grid shape 3-5 x 3-4 x 3-4, near
  face 0.60-0.70 m, bottom 2-8 cm below the base, centre up to 6 cm off the axis, and the
  obstacle's place and size), seeds 1 and 2 of each kind unless told otherwise. They were
  fixed (the code and the seeds) before any of them was run. Seeds 3, 4 and 5 (``EIGHTH``)
  were named in the eighth session before any of them was run (``--seeds 3 4 5``); seeds 6, 7
  and 8 (``NINTH``) in the ninth session, before any of them was drawn or run; seeds 9, 10 and
  11 (``TENTH``) in the tenth session, before any of them was drawn or run; seeds 12, 13 and
  14 (``ELEVENTH``) in the eleventh session, before any of them was drawn or run.

Each world runs the whole simulated rig on the SimClock with every candidate direction of
profile ``sim`` that reaches a cell of its grid, against the full-knowledge oracle and the
learnable oracle (the same directions and rule), with the ground-truth audit of the arm path.

    .venv/bin/python tests/obstacle_family.py --set seen [--kind table] [--only NAME]
    .venv/bin/python tests/obstacle_family.py --set new --seeds 1 2 --json /tmp/new.jsonl

Run it under ``flock /work/wt/heavy.lock nice -n 10`` (20-50 s of CPU a world).
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass

from simrig import model, profile
from test_directions import _box, direction_pass, direction_pass_or_none, explore_by_direction
from test_obstacle_worlds import (
    _post,
    _wall,
    obstacle_worlds,
    profile_directions,
    world_grid,
    world_rule,
)

from hapex.core.grid import GridSpec, Index
from hapex.core.oracle import learnable, oracle
from hapex.core.world import Box, World
from hapex.sim.audit import arm_world_contacts

KINDS = ("overhang", "table", "wall-gap", "pillars", "clutter")
# The new seeds of the eighth session, committed before any of their worlds was drawn or run.
EIGHTH = (3, 4, 5)
# The new seeds of the ninth session, committed before any of their worlds was drawn or run.
NINTH = (6, 7, 8)
# The new seeds of the tenth session, committed before any of their worlds was drawn or run.
TENTH = (9, 10, 11)
# The new seeds of the eleventh session, committed before any of their worlds was drawn or run.
ELEVENTH = (12, 13, 14)


@dataclass(frozen=True)
class FamilyWorld:
    kind: str
    name: str
    grid: GridSpec
    world: World


def _table(g: GridSpec, w: tuple[int, int], d: tuple[int, int], h: int) -> tuple[Box, ...]:
    """A top half a cell thick at the bottom of row ``h`` over columns ``w`` x layers ``d``, on
    four thin legs at its corners up through row ``h - 1``."""
    lo = g.cell_bounds_m((w[0], h, d[0]))[0]
    hi = g.cell_bounds_m((w[1], h, d[1]))[1]
    top = Box(tuple(lo), (hi[0], hi[1], lo[2] + g.cell_size_m / 2))
    legs = tuple(_post(g, (ww, h - 1, dd), h - 1) for ww in w for dd in d)
    return (top, *legs)


def seen_worlds() -> Iterator[FamilyWorld]:
    """The sixth session's 20 worlds, as its BENCHMARKS 3a table describes them."""
    g = world_grid()
    for kind, w in obstacle_worlds(g).items():
        yield FamilyWorld(kind, "base 4x3x3", g, w)
    g5 = GridSpec.placed((5, 3, 3), 0.06, 0.66, -0.04)
    g44 = GridSpec.placed((4, 4, 3), 0.06, 0.64, -0.06)
    g34 = GridSpec.placed((4, 3, 4), 0.06, 0.62, -0.04)
    yield FamilyWorld(
        "overhang", "5x3x3, shelf w1-4", g5,
        World("o5", (_box(g5, [(1, 2, 1), (4, 2, 2)], below_floor=False),)),
    )  # fmt: skip
    yield FamilyWorld(
        "overhang", "4x4x3 @0.64, shelf h2 d1-2", g44,
        World("o44", (_box(g44, [(0, 2, 1), (3, 2, 2)], below_floor=False),)),
    )  # fmt: skip
    yield FamilyWorld(
        "overhang", "4x3x4 @0.62, shelf d2-3", g34,
        World("o34", (_box(g34, [(0, 2, 2), (3, 2, 3)], below_floor=False),)),
    )  # fmt: skip
    yield FamilyWorld("table", "5x3x3, top w1-4", g5, World("t5", _table(g5, (1, 4), (1, 2), 2)))
    yield FamilyWorld(
        "table", "4x4x3 @0.64, top h3", g44, World("t44", _table(g44, (0, 3), (1, 2), 3))
    )
    yield FamilyWorld(
        "table", "4x3x4 @0.62, top d1-3 w0-2", g34, World("t34", _table(g34, (0, 2), (1, 3), 2))
    )
    yield FamilyWorld(
        "wall-gap", "5x3x3, gap w1-3 h1", g5, World("w5", _wall(g5, 1, {(1, 1), (2, 1), (3, 1)}))
    )
    yield FamilyWorld(
        "wall-gap", "4x4x3 @0.64, gap w1-2 h1-2", g44,
        World("w44", _wall(g44, 1, {(1, 1), (2, 1), (1, 2), (2, 2)})),
    )  # fmt: skip
    yield FamilyWorld(
        "wall-gap", "4x3x4 @0.62, wall d2, gap w2 h1", g34, World("w34", _wall(g34, 2, {(2, 1)}))
    )
    yield FamilyWorld(
        "pillars", "5x3x3, 3 pillars", g5,
        World("p5", (_post(g5, (1, 2, 1), 2), _post(g5, (3, 2, 1), 2), _post(g5, (2, 2, 2), 2))),
    )  # fmt: skip
    yield FamilyWorld(
        "pillars", "4x4x3 @0.64", g44,
        World("p44", (_post(g44, (1, 3, 1), 3), _post(g44, (2, 3, 2), 3))),
    )  # fmt: skip
    yield FamilyWorld(
        "pillars", "4x3x4 @0.62, near", g34,
        World("p34", (_post(g34, (1, 2, 0), 2), _post(g34, (2, 2, 2), 2))),
    )  # fmt: skip
    clutter = {
        "5x3x3, 4 boxes": (g5, [((0, 0, 0), 0, True), ((4, 0, 0), 1, True),
                                ((2, 1, 1), 0, True), ((1, 0, 2), 0, True)]),
        "4x4x3 @0.64, one off the floor": (g44, [((0, 0, 0), 0, True), ((3, 0, 0), 1, True),
                                                 ((1, 2, 1), 0, False)]),
        "4x3x4 @0.62, 3 elsewhere": (g34, [((1, 0, 0), 0, True), ((3, 0, 1), 1, True),
                                           ((2, 0, 2), 0, True)]),
    }  # fmt: skip
    for name, (g, spec) in clutter.items():
        yield FamilyWorld("clutter", name, g, World(f"c {name}", _columns(g, spec)))


def _columns(g: GridSpec, spec: list[tuple[Index, int, bool]]) -> tuple[Box, ...]:
    """Boxes over a cell and the ``n`` cells above it; down through the floor where asked."""
    return tuple(_box(g, [c, (c[0], c[1] + n, c[2])], below_floor=floor) for c, n, floor in spec)


def _span(rng: random.Random, n: int, lo: int, least: int) -> tuple[int, int]:
    """A run of at least ``least`` indices within lo..n-1."""
    a = rng.randint(lo, n - least)
    return a, rng.randint(a + least - 1, n - 1)


def drawn_world(kind: str, seed: int) -> FamilyWorld:
    """A world of ``kind`` drawn from ``seed``: its grid's shape and place, and its obstacle."""
    rng = random.Random(f"{kind}:{seed}")
    shape = (rng.randint(3, 5), rng.randint(3, 4), rng.randint(3, 4))
    near_x = round(rng.uniform(0.60, 0.70), 3)
    bottom = round(rng.uniform(-0.08, -0.02), 3)
    centre = round(rng.uniform(-0.06, 0.06), 3)
    g = GridSpec.placed(shape, 0.06, near_x, bottom, centre)
    nw, nh, nd = shape
    boxes: tuple[Box, ...]
    if kind == "overhang":
        w, d = _span(rng, nw, 0, 2), _span(rng, nd, 1, 1)
        h = rng.randint(nh - 2, nh - 1)
        boxes = (_box(g, [(w[0], h, d[0]), (w[1], nh - 1, d[1])], below_floor=False),)
    elif kind == "table":
        w, d = _span(rng, nw, 0, 2), _span(rng, nd, 1, 2)
        boxes = _table(g, w, d, nh - 1)
    elif kind == "wall-gap":
        d0 = rng.randint(1, nd - 2)
        gw, gh = _span(rng, nw, 0, 1), _span(rng, nh - 1, 0, 1)
        gap = {(a, b) for a in range(gw[0], gw[1] + 1) for b in range(gh[0], gh[1] + 1)}
        boxes = _wall(g, d0, gap)
    elif kind == "pillars":
        cols = [(a, b) for a in range(nw) for b in range(nd)]
        chosen = rng.sample(cols, rng.randint(1, 3))
        boxes = tuple(_post(g, (a, nh - 1, b), nh - 1) for a, b in chosen)
    elif kind == "clutter":
        picked: list[Box] = []
        for _ in range(rng.randint(2, 4)):
            a, b = rng.randrange(nw), rng.randrange(nd)
            tall = rng.randint(0, 1)
            floating = rng.random() < 0.25
            h0 = 1 if floating else 0
            picked.append(_box(g, [(a, h0, b), (a, h0 + tall, b)], below_floor=not floating))
        boxes = tuple(picked)
    else:
        raise ValueError(kind)
    name = f"seed {seed}: {nw}x{nh}x{nd} @{near_x:.3f} z{bottom:+.3f} y{centre:+.3f}"
    return FamilyWorld(kind, name, g, World(f"{kind}-{seed}", boxes))


def new_worlds(seeds: list[int]) -> Iterator[FamilyWorld]:
    for seed in seeds:
        for kind in KINDS:
            yield drawn_world(kind, seed)


def measure(fw: FamilyWorld) -> dict[str, object]:
    """Explore one world; its completeness against both oracles, the truth, the audit."""
    t0 = time.process_time()
    g, world, rule = fw.grid, fw.world, world_rule()
    dirs = [d for d in profile_directions() if direction_pass_or_none(g, d) is not None]
    cells, _at, path = explore_by_direction(world, g, dirs, rule)
    prof = profile()
    tables = [direction_pass(g, d).table for d in dirs]
    body = (prof.body.min_m, prof.body.max_m, model().body_exempt_capsules())
    truth = oracle(g, world, tables, rule, *body)
    learn = learnable(g, world, tables, rule, *body, through=prof.grid.through_probes)
    share, missed = truth.completeness(cells)
    missed_learnable: list[Index] = [i for i in missed if i in learn.probeable]
    return {
        "kind": fw.kind,
        "name": fw.name,
        "directions": len(dirs),
        "oracle": len(truth.probeable),
        "learnable": len(learn.probeable),
        "classified": len(truth.probeable) - len(missed),
        "completeness": share,
        "missed": missed,
        "missed_learnable": missed_learnable,
        "against_truth": truth.against_truth(cells),
        "arm_contacts": len(arm_world_contacts(model(), path, world, every=5)),
        "cpu_s": time.process_time() - t0,
    }


def _row(r: dict[str, object]) -> str:
    def cells(xs: object) -> str:
        return ", ".join(str(tuple(x)) for x in xs) if xs else "none"  # type: ignore[attr-defined]

    return (
        f"| {r['kind']} | {r['name']} | {r['oracle']} | {r['learnable']} | "
        f"{100 * float(r['completeness']):.1f} % | {cells(r['missed'])} | "  # type: ignore[arg-type]
        f"{cells(r['missed_learnable'])} | {len(r['against_truth'])} | "  # type: ignore[arg-type]
        f"{r['arm_contacts']} | {float(r['cpu_s']):.0f} s |"  # type: ignore[arg-type]
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--set", choices=("seen", "new"), default="seen")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--kind", choices=KINDS, action="append")
    ap.add_argument("--only", help="worlds whose name contains this")
    ap.add_argument("--json", help="append one JSON line per world to this file")
    a = ap.parse_args(argv)
    worlds = seen_worlds() if a.set == "seen" else new_worlds(a.seeds)
    print("| kind | world | oracle | learnable | completeness | missed | of them learnable "
          "| against the truth | arm contacts | CPU |")  # fmt: skip
    print("|---|---|---:|---:|---:|---|---|---:|---:|---:|")
    pooled: dict[str, list[int]] = {}
    for fw in worlds:
        if (a.kind and fw.kind not in a.kind) or (a.only and a.only not in fw.name):
            continue
        r = measure(fw)
        print(_row(r), flush=True)
        p = pooled.setdefault(fw.kind, [0, 0, 0])
        p[0] += int(r["classified"])  # type: ignore[call-overload]
        p[1] += int(r["oracle"])  # type: ignore[call-overload]
        p[2] += len(r["missed_learnable"])  # type: ignore[arg-type]
        if a.json:
            with open(a.json, "a") as f:
                f.write(json.dumps(r) + "\n")
    for kind, (n, of, ml) in pooled.items():
        print(f"{kind}: {n} / {of} ({100 * n / of:.1f} %), learnable missed {ml}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
