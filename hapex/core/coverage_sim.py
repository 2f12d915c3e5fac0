"""The grid-only coverage simulator (the seed thesis's section 6.2): planners without the arm.

Ground truth: a cell is occupied when a box of the :class:`World` overlaps it
(``world.occupies(*grid.cell_bounds_m(i))``); every other cell is free.

Start: the tool starts in the start cell, by default ``(0, 0, 0)`` — width 0 (the robot's
right, smallest y), height 0 (the bottom), the nearest layer — which is the thesis's ``[0, 0]``.
Reaching the start cell is not part of the grid path (the tool enters the grid from the known
space in front of the robot); the start cell must be free in the ground truth.

Cost model, in cells of side ``cell_size_m``:

- a probe that finds a free cell is a *move*: one cell, and the tool is then in that cell;
- a probe that finds an occupied cell is a *bump*: one cell (half there, half back), the tool
  stays where it was and the cell is classified occupied;
- a *transit* costs its path length through known-free cells (``len(path) - 1``), before
  the probe that ends it.

When the planner is done the simulator marks the unknown cells that cannot be approached
``blocked`` (:meth:`ExplorationMap.mark_enclosed`).

``lower_bound_m``: every free cell reachable from the start through free in-reach cells must be
entered once (all but the start cost one move) and every occupied cell bordering one of them
must be bumped once: ``(free reachable - 1 + occupied bordering them) * cell_size_m``.

Pure and deterministic for a given seed.
"""

from __future__ import annotations

import random
from collections import deque
from collections.abc import Set
from dataclasses import dataclass

from hapex.core.grid import CellState, GridSpec, Index
from hapex.core.map import ExplorationMap
from hapex.core.planners.base import Planner, Step, check_step
from hapex.core.world import Box, World
from hapex.errors import UserError

DEFAULT_START: Index = (0, 0, 0)


@dataclass(frozen=True)
class Visit:
    """One probe: the target, what it turned out to be, and the transit before it."""

    target: Index
    state: CellState
    path: tuple[Index, ...]


@dataclass(frozen=True)
class CoverageResult:
    planner: str
    world: str
    grid: GridSpec
    seed: int
    start: Index
    moves: int
    bumps: int
    transits: int
    transit_cells: int
    cells: dict[str, int]
    lower_bound_m: float
    visits: tuple[Visit, ...]
    final_map: ExplorationMap

    @property
    def grid_path_cells(self) -> int:
        return self.moves + self.bumps + self.transit_cells

    @property
    def grid_path_m(self) -> float:
        return self.grid_path_cells * self.grid.cell_size_m

    @property
    def transit_path_m(self) -> float:
        return self.transit_cells * self.grid.cell_size_m

    def summary(self) -> dict[str, object]:
        """The fields of the ``hapex bench coverage --json`` object."""
        return {
            "planner": self.planner,
            "world": self.world,
            "grid": self.grid.format_shape(),
            "cell_size_m": self.grid.cell_size_m,
            "origin_m": list(self.grid.origin_m),
            "seed": self.seed,
            "start": list(self.start),
            "grid_path_m": round(self.grid_path_m, 9),
            "moves": self.moves,
            "bumps": self.bumps,
            "transits": self.transits,
            "transit_path_m": round(self.transit_path_m, 9),
            "lower_bound_m": round(self.lower_bound_m, 9),
            "cells": dict(self.cells),
        }


def occupied_cells(grid: GridSpec, world: World) -> frozenset[Index]:
    """The ground truth: cells a world box overlaps."""
    return frozenset(i for i in grid.indices() if world.occupies(*grid.cell_bounds_m(i)))


def random_world(grid: GridSpec, seed: int, max_boxes: int = 4, max_side_cells: int = 4) -> World:
    """A world of 1..``max_boxes`` random boxes on the cell boundaries of ``grid``.

    Each box spans 1..``max_side_cells`` cells along every axis; the start cell ``(0, 0, 0)``
    is kept free. Deterministic for a given seed (named ``random-<seed>``).
    """
    rng = random.Random(seed)
    boxes = []
    for k in range(rng.randint(1, max_boxes)):
        lo = [rng.randrange(n) for n in grid.shape]
        if lo == [0, 0, 0]:
            lo[0] = min(1, grid.shape[0] - 1)
        hi = [
            min(n, a + rng.randint(1, max_side_cells)) - 1
            for a, n in zip(lo, grid.shape, strict=True)
        ]
        lo_m = grid.cell_bounds_m((lo[0], lo[1], lo[2]))[0]
        hi_m = grid.cell_bounds_m((hi[0], hi[1], hi[2]))[1]
        boxes.append(Box(lo_m, hi_m, f"box{k + 1}"))
    world = World(f"random-{seed}", tuple(boxes))
    if world.occupies(*grid.cell_bounds_m(DEFAULT_START)):
        world = World(
            world.name, tuple(b for b in boxes if not b.contains(grid.center_m(DEFAULT_START)))
        )
    return world


def reachable_free(
    grid: GridSpec, occupied: Set[Index], in_reach: Set[Index], start: Index
) -> set[Index]:
    """Free in-reach cells connected to ``start`` through free in-reach cells."""
    seen = {start}
    queue = deque([start])
    while queue:
        cur = queue.popleft()
        for n in grid.neighbours6(cur):
            if n not in seen and n in in_reach and n not in occupied:
                seen.add(n)
                queue.append(n)
    return seen


def lower_bound_cells(
    grid: GridSpec, occupied: Set[Index], in_reach: Set[Index], start: Index
) -> int:
    free = reachable_free(grid, occupied, in_reach, start)
    bordering = {n for c in free for n in grid.neighbours6(c) if n in occupied and n in in_reach}
    return len(free) - 1 + len(bordering)


def simulate(
    planner: Planner,
    world: World,
    grid: GridSpec | None = None,
    in_reach: Set[Index] | None = None,
    start: Index = DEFAULT_START,
    max_steps: int | None = None,
) -> CoverageResult:
    """Run ``planner`` to completion on the ground truth of ``world``."""
    grid = grid or planner.grid
    occupied = occupied_cells(grid, world)
    reach: Set[Index] = frozenset(grid.indices()) if in_reach is None else in_reach
    if not grid.contains(start):
        raise UserError(f"start cell {start} is outside the grid {grid.format_shape()}")
    if start in occupied:
        raise UserError(f"start cell {start} is occupied in world {world.name!r}")
    if start not in reach:
        raise UserError(f"start cell {start} is out of reach")
    cells = ExplorationMap(grid)
    cells.mark_out_of_reach(reach)
    cells.classify(start, CellState.FREE)
    current = start
    moves = bumps = transits = transit_cells = 0
    visits: list[Visit] = []
    limit = max_steps if max_steps is not None else 4 * grid.cell_count + 10
    for _ in range(limit):
        step: Step | None = planner.next_step(cells, current, reach)
        if step is None:
            break
        check_step(step, cells, current, reach)
        if step.is_transit:
            transits += 1
            transit_cells += step.transit_cells
            current = step.launch
        if step.target in occupied:
            cells.classify(step.target, CellState.OCCUPIED)
            bumps += 1
            visits.append(Visit(step.target, CellState.OCCUPIED, step.path))
        else:
            cells.classify(step.target, CellState.FREE)
            moves += 1
            current = step.target
            visits.append(Visit(step.target, CellState.FREE, step.path))
    else:
        raise RuntimeError(f"planner {planner.name!r} did not finish within {limit} steps")
    cells.mark_enclosed()
    return CoverageResult(
        planner=planner.name,
        world=world.name,
        grid=grid,
        seed=planner.seed,
        start=start,
        moves=moves,
        bumps=bumps,
        transits=transits,
        transit_cells=transit_cells,
        cells=cells.counts_by_name(),
        lower_bound_m=lower_bound_cells(grid, occupied, reach, start) * grid.cell_size_m,
        visits=tuple(visits),
        final_map=cells,
    )
