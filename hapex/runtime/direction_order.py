"""Which direction group comes next (:func:`hapex.runtime.passes.explore_passes`): nearest
first, by what the turn to it costs; and, once no direction has an ordinary probe left, the
through probes across the fewest unknown cells first."""

from __future__ import annotations

from collections.abc import Collection, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hapex.core.directions import angle_deg
from hapex.core.grid import CellState, GridSpec, Index
from hapex.core.map import ExplorationMap
from hapex.core.probe_options import ProbeRule, RefusalCache, probeable_cells
from hapex.core.probe_through import ThroughCache, openable, probeable_through
from hapex.core.turn_cost import cheapest_turn
from hapex.runtime.rig import Rig

if TYPE_CHECKING:
    from hapex.runtime.passes import Pass


def direction_order(
    rig: Rig,
    grid: GridSpec,
    passes: list[Pass],
    free: frozenset[Index],
    current: int | None,
    q_now: np.ndarray | None,
) -> list[int]:
    """Nearest first: ``current`` itself, then (with ``q_now``, the arm's joints) by
    :func:`turn_order`; by the stick's axis angle from ``current`` (the first direction when
    None) otherwise."""
    if current is not None and q_now is not None:
        return turn_order(rig, grid, passes, free, current, q_now)
    ref = passes[current if current is not None else 0].table.axis
    return sorted(
        range(len(passes)), key=lambda k: (round(angle_deg(ref, passes[k].table.axis), 6), k)
    )


@dataclass(frozen=True)
class Choice:
    """What the choice of the next group reads, with the arm at rest: the rig (its scene), the
    grid, the candidate directions, the map, the probe rule, the current direction (None before
    the first group) and the arm's joints (read on the loop; None: by axis angle)."""

    rig: Rig
    grid: GridSpec
    passes: list[Pass]
    cells: ExplorationMap
    rule: ProbeRule | None
    current: int | None
    q_now: np.ndarray | None = None

    def candidates(self) -> Iterator[tuple[int, list[Index]]]:
        """Each direction nearest first (:func:`direction_order`) with its unknown targets in
        reach, those with none left out."""
        unknown = [i for i in self.grid.indices() if self.cells.is_unknown(i)]
        order = direction_order(
            self.rig, self.grid, self.passes, self.free, self.current, self.q_now
        )
        for k in order:
            targets = [i for i in unknown if self.passes[k].reach.is_in_reach(i)]
            if targets:
                yield k, targets

    @property
    def free(self) -> frozenset[Index]:
        return frozenset(self.cells.cells(CellState.FREE))

    @property
    def version(self) -> int:
        return self.cells.grid.cell_count - self.cells.unknown_count


def next_direction(
    choice: Choice, exhausted: dict[int, int], cache: RefusalCache | None = None
) -> int | None:
    """The direction to explore with next: nearest to the current one first
    (:func:`direction_order`), the first with a possible probe now; None when none has one."""
    c, free = choice, choice.free
    for k, targets in c.candidates():
        if exhausted.get(k) == c.version:
            continue
        hits = probeable_cells(
            [c.passes[k].table], c.rig.scene, c.grid, free, targets,
            c.rule or ProbeRule(0.0, 0.0), True, cache,
        )  # fmt: skip
        if hits:
            return k
    return None


def next_through(
    choice: Choice,
    exhausted: dict[int, tuple[int, int]],
    through: ThroughCache,
    suspect: Collection[Index] = (),
) -> tuple[int, int, int] | None:
    """The direction of the next group of through probes (:mod:`hapex.core.probe_through`):
    the one with a through probe across the fewest unknown cells, nearest first
    (:func:`direction_order`) among equals; ``(direction, fewer than, at most)``: the group
    makes its through probes across more than the first and at most the second number of
    cells. None when no direction has one. ``exhausted[k] = (map version, n)``: direction
    ``k``'s group across up to ``n`` cells learned nothing with the map as it is.

    Across fewer cells first, over every direction: such a probe is less likely to meet
    something, and a contact makes fewer cells suspect (none of them is crossed again). A
    probe across two cells, the object in the first, made the free second one suspect before
    the probe across it alone was tried (the benchmark world's (3, h, 5) behind the floor
    object, with the groups in another order: three cells lost, BENCHMARKS 3a, ninth session).
    """
    c, free = choice, choice.free
    unknown = [i for i in c.grid.indices() if c.cells.is_unknown(i)]
    open_ = openable(c.grid, unknown, free, suspect)
    best: tuple[int, int, int] | None = None
    for k, targets in c.candidates():
        done = exhausted.get(k)
        floor = done[1] if done is not None and done[0] == c.version else 0
        found = probeable_through(
            [c.passes[k].table], c.rig.scene, c.grid, free, open_, targets,
            c.rule or ProbeRule(0.0, 0.0), False, through, keys=[k],
        )  # fmt: skip
        sizes = [len(x) for _k, _l, x in found.values() if len(x) > floor]
        if sizes and (best is None or min(sizes) < best[2]):
            best = (k, floor, min(sizes))
            if best[2] <= 1:
                break  # none crosses fewer
    return best


def turn_order(
    rig: Rig,
    grid: GridSpec,
    passes: list[Pass],
    free: frozenset[Index],
    current: int,
    q_now: np.ndarray,
) -> list[int]:
    """The directions by what turning to them costs from joints ``q_now`` at ``current``:
    ``current`` first (no turn), then by the time the slowest joint takes, at the joints' speed
    limits, to the direction's reach-table pose at the cheapest known-free near-face cell it
    reaches (the cells a group enters by; any near-face cell it reaches when none is free),
    then by the stick's axis angle. A turn between the arm's configurations for a stick yawed
    left and one yawed right swings the base half a turn; nearest by axis angle alone went
    back and forth between them (BENCHMARKS 3a, ninth session)."""
    ref = passes[current].table.axis
    speed = np.asarray(rig.arm.limits.speed_rad_s, dtype=float)
    near = [i for i in grid.indices() if i[2] == 0]

    def key(k: int) -> tuple[int, float, float, int]:
        angle = round(angle_deg(ref, passes[k].table.axis), 6)
        if k == current:
            return (0, 0.0, angle, k)
        reach = passes[k].reach
        cells = [i for i in near if i in free and reach.is_in_reach(i)] or near
        best = cheapest_turn(passes[k].model, q_now, reach, cells, speed)
        return (1, best[0] if best is not None else float("inf"), angle, k)

    return sorted(range(len(passes)), key=key)
