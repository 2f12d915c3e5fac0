"""Which probes are possible, given what is known: the test behind "blocked means nothing
could be done", and (with the world's ground truth instead of the map) the oracle.

A probe of ``target`` at one direction (its :class:`ArmModel` and reach table) launches either
from a known-free face neighbour in reach, or, for a nearest-layer cell, from the free point in
front of it outside the grid. It is possible when the probe rule allows its step
(:mod:`hapex.core.directions`) and the straight line passes :func:`check_line` against the scene
with only the target open to the stick. Pure and synchronous.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from hapex.config import ToolConfig
from hapex.core.approach import LineCheck, check_line, planned_capsules
from hapex.core.collision import CollisionScene
from hapex.core.directions import probe_kind
from hapex.core.grid import GridSpec, Index
from hapex.core.reach import ReachMap


@dataclass(frozen=True)
class ProbeRule:
    """The thesis's rule (section 6.3): lateral probes at least ``lateral_min_deg`` off the
    stick axis, axial probes within ``axial_max_deg`` of it."""

    lateral_min_deg: float = 40.0
    axial_max_deg: float = 10.0

    def allows(self, axis: np.ndarray, step: np.ndarray) -> bool:
        return probe_kind(axis, step, self.lateral_min_deg, self.axial_max_deg) is not None

    def refusal(self, axis: np.ndarray, step: np.ndarray) -> str | None:
        """Why the step is refused at this stick axis, or None."""
        if self.allows(axis, step):
            return None
        from hapex.core.directions import angle_deg

        return (
            f"probe rule: the move is {angle_deg(axis, step):.0f} deg off the stick axis "
            f"(lateral needs >= {self.lateral_min_deg:g}, axial <= {self.axial_max_deg:g})"
        )


def tool_rule(tool: ToolConfig) -> ProbeRule:
    """The probe rule of a profile's ``[tool]`` (``probe_lateral_min_deg``,
    ``probe_axial_max_deg``): the one every explorer applies unless told otherwise."""
    return ProbeRule(tool.probe_lateral_min_deg, tool.probe_axial_max_deg)


@dataclass(frozen=True, eq=False)
class DirectionTable:
    """One candidate direction ready to use: its model (exploring rotation = the direction)
    and its reach table, computed before the arm moves."""

    model: object  # ArmModel (kept loose so tests can pass look-alikes)
    reach: ReachMap

    @property
    def in_reach(self) -> frozenset[Index]:
        return frozenset(i for i in self.reach.grid.indices() if self.reach.is_in_reach(i))

    @property
    def axis(self) -> np.ndarray:
        return np.asarray(self.model.exploring_rotation()[:, 2])  # type: ignore[attr-defined]


def front_point(grid: GridSpec, index: Index) -> np.ndarray:
    """The point in front of a nearest-layer cell, outside the grid (known free)."""
    return np.asarray(grid.center_m(index), dtype=float) - np.array([grid.cell_size_m, 0.0, 0.0])


def front_configuration(
    model: object, scene: CollisionScene | None, grid: GridSpec, reach: ReachMap, cell: Index
) -> np.ndarray | None:
    """An arm configuration with the tip in front of ``cell`` that collides with nothing."""
    q_seed = reach.q_of(cell)
    if q_seed is None:
        return None
    ik = model.ik_tip(front_point(grid, cell), q_seed)  # type: ignore[attr-defined]
    if not ik.converged:
        return None
    if scene is not None and scene.check_open(planned_capsules(model, ik.q), ()).collides:
        return None
    return np.asarray(ik.q)


# Refused probe lines already checked: (direction, target, launch) -> the cells the line
# collided with (refused again while all of them are obstacles), or None when the scene had no
# part in the refusal (refused for good).
RefusalCache = dict[tuple[int, Index, Index | None], frozenset[Index] | None]


def _line_ok(
    cache: RefusalCache | None,
    key: tuple[int, Index, Index | None],
    free: Collection[Index],
    run: Callable[[], LineCheck],
) -> bool:
    if cache is not None and key in cache:
        blocking = cache[key]
        if blocking is None or not any(c in free for c in blocking):
            return False
    chk = run()
    if not chk.ok and cache is not None:
        cache[key] = chk.blocking or None
    return chk.ok


def find_probe(
    table: DirectionTable,
    scene: CollisionScene | None,
    grid: GridSpec,
    free: Collection[Index],
    target: Index,
    rule: ProbeRule,
    front: bool = True,
    cache: RefusalCache | None = None,
) -> Index | None | bool:
    """A launch for a safe probe of ``target`` at this direction: a free neighbour's index,
    None for the front point, or False when there is none. ``cache`` (one per scene whose
    obstacles only ever become free) skips lines refused before that are refused still."""
    tag = id(table.reach)
    reach = table.reach
    if not reach.is_in_reach(target):
        return False
    axis = table.axis
    center = np.asarray(grid.center_m(target), dtype=float)
    for n in grid.neighbours6(target):
        if n not in free or not reach.is_in_reach(n):
            continue
        step_m = center - np.asarray(grid.center_m(n), dtype=float)
        if not rule.allows(axis, step_m):
            continue
        q_n = reach.q_of(n)
        assert q_n is not None

        def line(q: np.ndarray = q_n) -> LineCheck:
            return check_line(table.model, scene, q, center, frozenset({target}))

        if _line_ok(cache, (tag, target, n), free, line):
            return n
    if front and target[2] == 0 and rule.allows(axis, np.array([1.0, 0.0, 0.0])):
        q_front = front_configuration(table.model, scene, grid, reach, target)
        if q_front is not None:

            def front_line(q: np.ndarray = q_front) -> LineCheck:
                return check_line(table.model, scene, q, center, frozenset({target}))

            if _line_ok(cache, (tag, target, None), free, front_line):
                return None
    return False


def probeable_cells(
    tables: Sequence[DirectionTable],
    scene: CollisionScene | None,
    grid: GridSpec,
    free: Collection[Index],
    targets: Iterable[Index],
    rule: ProbeRule,
    first_only: bool = False,
    cache: RefusalCache | None = None,
) -> dict[Index, tuple[int, Index | None]]:
    """Every target with a safe probe at some direction: ``{target: (direction, launch)}``
    (the first direction in ``tables`` order that has one). ``first_only`` stops at one."""
    out: dict[Index, tuple[int, Index | None]] = {}
    for t in targets:
        for k, table in enumerate(tables):
            launch = find_probe(table, scene, grid, free, t, rule, cache=cache)
            if launch is not False:
                out[t] = (k, launch if isinstance(launch, tuple) else None)
                break
        if first_only and out:
            break
    return out
