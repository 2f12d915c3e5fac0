"""The ground-truth oracle for ``hapex bench explore``: which cells some candidate probe could
classify with full knowledge of the world, and how much of that a run classified."""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np

from hapex.config import Profile
from hapex.core.grid import GridSpec, Index
from hapex.core.map import ExplorationMap
from hapex.core.oracle import OracleResult, learnable, oracle, reachable_free
from hapex.core.oracle_dense import DenseSettings, Stage, dense_verdicts, hemisphere_directions
from hapex.core.world import World
from hapex.runtime.direction_setup import direction_passes, probe_rule
from hapex.runtime.passes import Pass


def world_oracle(
    profile: Profile, grid: GridSpec, world: World, passes: list[Pass] | None = None
) -> OracleResult:
    """:func:`hapex.core.oracle.oracle` with the profile's candidate directions."""
    return _with_profile(oracle, profile, grid, world, passes or direction_passes(profile, grid))


def world_learnable(
    profile: Profile, grid: GridSpec, world: World, passes: list[Pass]
) -> OracleResult:
    """:func:`hapex.core.oracle.learnable` with the profile's candidate directions (and its
    through probes)."""
    return _with_profile(
        partial(learnable, through=profile.grid.through_probes), profile, grid, world, passes
    )


def _with_profile(
    fn: Callable[..., OracleResult],
    profile: Profile,
    grid: GridSpec,
    world: World,
    passes: list[Pass],
) -> OracleResult:
    return fn(
        grid,
        world,
        [p.table for p in passes],
        probe_rule(profile),
        profile.body.min_m,
        profile.body.max_m,
        passes[0].model.body_exempt_capsules(),
    )


def oracle_report(result: OracleResult, cells: ExplorationMap) -> dict[str, Any]:
    """The summary keys: probe-able cells, completeness against them, the cells missed, and
    the cells classified against the ground truth."""
    completeness, missed = result.completeness(cells)
    return {
        "oracle_probeable": len(result.probeable),
        "completeness": completeness,
        "missed_cells": [list(i) for i in missed],
        "against_truth": [list(i) for i in result.against_truth(cells)],
    }


def dense_report(
    profile: Profile,
    grid: GridSpec,
    world: World,
    passes: list[Pass],
    truth: OracleResult,
    step_deg: float = 10.0,
) -> dict[str, Any]:
    """The upper-bound oracle (:mod:`hapex.core.oracle_dense`) over every cell the candidate
    directions leave that a probe could classify at all (a truly free cell connected to the
    near face, or an obstacle cell next to one): how many a denser set of directions probes,
    and for each cell left, how far its best (direction, launch) pair got."""
    occupied = truth.occupied
    free = reachable_free(grid, occupied)
    left = [
        i
        for i in grid.indices()
        if i not in truth.probeable
        and (i in free or (i in occupied and any(n in free for n in grid.neighbours6(i))))
    ]
    seeds_at: dict[Index, list[np.ndarray]] = {}
    for i in grid.indices():
        qs = [q for p in passes if (q := p.reach.q_of(i)) is not None]
        seeds_at[i] = qs
    model = passes[0].model
    verdicts = dense_verdicts(
        model,
        grid,
        occupied,
        free,
        left,
        probe_rule(profile),
        profile.body.min_m,
        profile.body.max_m,
        [np.asarray(profile.ready_rad), np.asarray(profile.home_rad)],
        seeds_at,
        DenseSettings(step_deg=step_deg),
    )
    found = [v for v in verdicts if v.stage is Stage.PROBEABLE]
    upper = len(truth.probeable) + len(found)
    return {
        "dense_directions": len(hemisphere_directions(step_deg)),
        "dense_checked": len(left),
        "dense_probeable_more": len(found),
        "upper_probeable": upper,
        "upper_blocked_at_best": grid.cell_count - upper,
        "dense_cells": [
            {
                "cell": list(v.cell),
                "truly": "occupied" if v.cell in occupied else "free",
                "verdict": v.stage.text,
                "how": None
                if v.how is None
                else [v.how[0].pitch_deg, v.how[0].yaw_deg, v.how[1] and list(v.how[1])],
                "pairs": {s.name.lower(): n for s, n in sorted(v.pairs.items())},
                "detail": v.detail,
            }
            for v in verdicts
        ],
    }
