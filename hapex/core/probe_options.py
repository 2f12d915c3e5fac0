"""Which probes are possible, given what is known: the test behind "blocked means nothing
could be done", and (with the world's ground truth instead of the map) the oracle.

A probe of ``target`` at one direction (its :class:`ArmModel` and reach table) launches either
from a known-free face neighbour in reach, or from a point outside the grid (taken as known
free): in front of a nearest-layer cell, or, where the profile says the space over the grid is
known free (``ProbeRule.from_above``), above a top-row cell. It is possible when the probe
rule allows its step (:mod:`hapex.core.directions`), the arm's pose at the launch collides with
nothing not known free (:func:`pose_clear`; an outside launch's pose likewise) and the straight
line passes :func:`check_line` against the scene with only the target open to the stick. Pure
and synchronous.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Iterable, Iterator, Sequence
from dataclasses import dataclass
from functools import partial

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
    # Probes of top-row cells from the point above them, outside the grid: only where the
    # profile says the space over the grid is known free (``[grid] above_known_free``).
    from_above: bool = False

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


def tool_rule(tool: ToolConfig, above_known_free: bool = False) -> ProbeRule:
    """The probe rule of a profile's ``[tool]`` (``probe_lateral_min_deg``,
    ``probe_axial_max_deg``) and its ``[grid] above_known_free``: the one every explorer
    applies unless told otherwise."""
    return ProbeRule(tool.probe_lateral_min_deg, tool.probe_axial_max_deg, above_known_free)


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


def above_launch(grid: GridSpec, index: Index) -> Index:
    """The launch of a probe from above a top-row cell: the index one row over the grid."""
    return (index[0], grid.shape[1], index[2])


def is_above(grid: GridSpec, launch: Index | None) -> bool:
    """Whether ``launch`` is a launch from above the grid (:func:`above_launch`)."""
    return launch is not None and launch[1] == grid.shape[1]


def above_point(grid: GridSpec, index: Index) -> np.ndarray:
    """The point above a top-row cell, outside the grid (known free)."""
    return np.asarray(grid.center_m(index), dtype=float) + np.array([0.0, 0.0, grid.cell_size_m])


def front_configuration(
    model: object, scene: CollisionScene | None, grid: GridSpec, reach: ReachMap, cell: Index
) -> np.ndarray | None:
    """An arm configuration with the tip in front of ``cell`` that collides with nothing."""
    return outside_configuration(model, scene, reach, cell, front_point(grid, cell))


def outside_configuration(
    model: object, scene: CollisionScene | None, reach: ReachMap, cell: Index, point: np.ndarray
) -> np.ndarray | None:
    """An arm configuration with the tip at ``point`` outside the grid next to ``cell`` (IK
    from the reach table's pose of ``cell``) that collides with nothing."""
    q_seed = reach.q_of(cell)
    if q_seed is None:
        return None
    ik = model.ik_tip(point, q_seed)  # type: ignore[attr-defined]
    if not ik.converged:
        return None
    if scene is not None and scene.check_open(planned_capsules(model, ik.q), ()).collides:
        return None
    return np.asarray(ik.q)


def pose_clear(scene: CollisionScene, model: object, q: np.ndarray) -> bool:
    """Whether the arm at ``q`` (its planned capsules) collides with nothing not known free:
    where a move may start. Kept in the scene's memo while it is sure to stand (clear stays
    clear as cells are freed; :mod:`hapex.core.answer_memo`)."""
    key = ("pose clear", q.shape, q.tobytes())
    clear = scene.answers.get(model, key)
    if clear is None:
        clear = not scene.check_open(planned_capsules(model, q), ()).collides
        scene.answers.put(model, key, clear, clear)
    return bool(clear)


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
    launch_ok: Callable[[Index], bool] | None = None,
) -> Index | None | bool:
    """A launch for a safe probe of ``target`` at this direction: a free neighbour's index,
    None for the front point, :func:`above_launch` for the point above a top-row cell (where
    ``rule.from_above``; both outside the grid, known free; ``front=False`` leaves them out),
    or False when there is none: the first of :func:`probe_launches` (a neighbour only where
    ``launch_ok`` says the tool can get to it, when given). ``cache`` (one per scene whose
    obstacles only ever become free) skips lines refused before that are refused still."""
    for launch in probe_launches(table, scene, grid, free, target, rule, front, cache):
        if launch is None or is_above(grid, launch) or launch_ok is None or launch_ok(launch):
            return launch
    return False


def probe_launches(
    table: DirectionTable,
    scene: CollisionScene | None,
    grid: GridSpec,
    free: Collection[Index],
    target: Index,
    rule: ProbeRule,
    front: bool = True,
    cache: RefusalCache | None = None,
) -> Iterator[Index | None]:
    """Every launch of a safe probe of ``target`` at this direction, as :func:`find_probe`
    gives the first: the free face neighbours in grid order, then the front point (None) and
    the point above (:func:`above_launch`). Checked one at a time, as asked for."""
    tag = id(table.reach)
    reach = table.reach
    if not reach.is_in_reach(target):
        return
    axis = table.axis
    center = np.asarray(grid.center_m(target), dtype=float)
    for n in grid.neighbours6(target):
        if n not in free or not reach.is_in_reach(n):
            continue
        step_m = center - np.asarray(grid.center_m(n), dtype=float)
        if not rule.allows(axis, step_m):
            continue
        q_n = np.asarray(reach.q_of(n), dtype=float)
        if scene is not None and not pose_clear(scene, table.model, q_n):
            # The arm cannot be there at this direction: :func:`check_line` checks the line's
            # steps, not its start (wall-gap seed 6: a launch whose stick lay in the wall's
            # cell counted by both oracles, BENCHMARKS 3a tenth session).
            continue

        def line(q: np.ndarray = q_n) -> LineCheck:
            return check_line(table.model, scene, q, center, frozenset({target}))

        if _line_ok(cache, (tag, target, n), free, line):
            yield n
    outside: list[tuple[Index | None, np.ndarray, np.ndarray]] = []
    if front and target[2] == 0:
        outside.append((None, front_point(grid, target), np.array([1.0, 0.0, 0.0])))
    if front and rule.from_above and target[1] == grid.shape[1] - 1:
        up = above_launch(grid, target)
        outside.append((up, above_point(grid, target), np.array([0.0, 0.0, -1.0])))
    for launch, point, step in outside:
        if not rule.allows(axis, step):
            continue
        q_out = outside_configuration(table.model, scene, reach, target, point)
        if q_out is None:
            continue

        def outside_line(q: np.ndarray = q_out) -> LineCheck:
            return check_line(table.model, scene, q, center, frozenset({target}))

        if _line_ok(cache, (tag, target, launch), free, outside_line):
            yield launch


def probeable_cells(
    tables: Sequence[DirectionTable],
    scene: CollisionScene | None,
    grid: GridSpec,
    free: Collection[Index],
    targets: Iterable[Index],
    rule: ProbeRule,
    first_only: bool = False,
    cache: RefusalCache | None = None,
    launch_ok: Callable[[int, Index], bool] | None = None,
) -> dict[Index, tuple[int, Index | None]]:
    """Every target with a safe probe at some direction: ``{target: (direction, launch)}``
    (the first direction in ``tables`` order that has one). ``first_only`` stops at one.
    ``launch_ok(direction, cell)``: a launch inside the grid counts only where it says the tool
    can get to it (the oracles': :class:`hapex.core.launch_reach.LaunchReach`)."""
    out: dict[Index, tuple[int, Index | None]] = {}
    for t in targets:
        for k, table in enumerate(tables):
            ok = None if launch_ok is None else partial(launch_ok, k)
            launch = find_probe(table, scene, grid, free, t, rule, cache=cache, launch_ok=ok)
            if launch is not False:
                out[t] = (k, launch if isinstance(launch, tuple) else None)
                break
        if first_only and out:
            break
    return out
