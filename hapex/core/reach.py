"""The per-cell IK table: which cell centres the stick tip reaches at the exploring orientation.

:func:`compute_reach` solves IK for every cell centre, seeded cell to cell: a breadth-first walk
over face neighbours starts at the cell nearest to where the start configuration puts the tip;
each cell is seeded from an already-solved neighbour (its BFS parent first, then the others), and
a cell that failed is tried again whenever another of its neighbours gets solved. So the whole
table lies on the branch of the start configuration and neighbouring cells get neighbouring
joint solutions (which :meth:`ReachMap.max_neighbour_step_rad` measures).

A solution is accepted only if it converged with joints 2 and 3 inside their limits, moves no
joint more than ``max_joint_step_rad`` from its seed (no branch flip between neighbours), keeps
every arm and tool capsule clear of the robot body box, and does not fold the arm onto itself
(stick, tool or hand against the shoulder, upper arm or forearm). Every other cell is out of
reach with the reason of its best attempt. The motion layer uses the table as its per-cell IK.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from enum import Enum
from types import MappingProxyType

import numpy as np

from hapex.core.grid import GridSpec, Index
from hapex.core.kinematics import ArmModel, Capsule, IKStatus, Part
from hapex.core.segment_geometry import segment_box_distance_m, segment_segment_distance_m

# A neighbouring cell's solution may move a joint this far from its seed, at most (rad).
DEFAULT_MAX_JOINT_STEP_RAD = 1.0

# Pairs checked for the arm folding onto itself: (moving part near the tool, arm link).
_SELF_PAIRS: tuple[tuple[str, str], ...] = tuple(
    (near, link)
    for near in ("tool_stick", "tool_sensor", "tool_handle", "link_6")
    for link in ("link_1", "link_2", "link_3")
)


class ReachReason(Enum):
    """Why a cell is, or is not, in reach."""

    IN_REACH = "in reach"
    IK_NOT_CONVERGED = "ik did not converge"
    JOINT_LIMITS = "joint limits"
    JOINT_JUMP = "solution jumps from its neighbour"
    BODY_COLLISION = "arm or tool hits the robot body"
    SELF_COLLISION = "arm folds onto itself"
    SINGULAR = "too close to a singularity"
    NOT_CONNECTED = "no solved neighbour to seed from"


@dataclass(frozen=True)
class ReachSettings:
    """Acceptance rules of the reach table.

    ``max_joint_step_rad``: largest joint move from a neighbour's solution (no branch flips).
    ``min_singular_value``: smallest allowed singular value of the 6x6 tip Jacobian (mixed
    m/rad and rad/rad units, as the control loop sees it); cells below it would stall the
    resolved-rate loop.
    """

    max_joint_step_rad: float = DEFAULT_MAX_JOINT_STEP_RAD
    min_singular_value: float = 0.02


@dataclass(frozen=True, eq=False)
class CellReach:
    """The IK outcome of one cell. ``q`` (rad) is set only when ``in_reach``."""

    index: Index
    reason: ReachReason
    q: np.ndarray | None
    position_error_m: float
    # Smallest singular value of the 6x6 tip Jacobian at ``q`` (m/rad and rad/rad mixed);
    # nan when no solution was found.
    sigma_min: float = float("nan")

    @property
    def in_reach(self) -> bool:
        return self.reason is ReachReason.IN_REACH


@dataclass(frozen=True, eq=False)
class ReachMap:
    """The per-cell IK table of one grid (read-only mapping index -> :class:`CellReach`)."""

    grid: GridSpec
    start_index: Index
    cells: Mapping[Index, CellReach] = field(repr=False)
    settings: ReachSettings = field(default_factory=lambda: ReachSettings())

    @property
    def in_reach_count(self) -> int:
        return sum(1 for c in self.cells.values() if c.in_reach)

    @property
    def out_of_reach_count(self) -> int:
        return len(self.cells) - self.in_reach_count

    @property
    def fraction_in_reach(self) -> float:
        return self.in_reach_count / len(self.cells) if self.cells else 0.0

    def is_in_reach(self, index: Index) -> bool:
        return self.cells[index].in_reach

    def q_of(self, index: Index) -> np.ndarray | None:
        """The IK solution of a cell (rad), or None when it is out of reach."""
        q = self.cells[index].q
        return None if q is None else q.copy()

    def reason_counts(self) -> dict[ReachReason, int]:
        out: dict[ReachReason, int] = {}
        for c in self.cells.values():
            out[c.reason] = out.get(c.reason, 0) + 1
        return out

    def neighbour_pairs(self) -> Iterator[tuple[Index, Index]]:
        """Every pair of face-neighbouring cells that are both in reach (each pair once)."""
        for idx, c in self.cells.items():
            if not c.in_reach:
                continue
            for n in self.grid.neighbours6(idx):
                if n > idx and self.cells[n].in_reach:
                    yield idx, n

    def max_neighbour_step_rad(self, model: ArmModel) -> float:
        """The largest single-joint difference between neighbouring in-reach cells' solutions
        (continuous joints modulo 2 pi): the continuity of the table."""
        worst = 0.0
        for a, b in self.neighbour_pairs():
            qa, qb = self.cells[a].q, self.cells[b].q
            assert qa is not None and qb is not None
            worst = max(worst, float(np.max(np.abs(model.joint_delta(qa, qb)))))
        return worst


def _body_collision(model: ArmModel, caps: list[Capsule]) -> bool:
    """Any capsule (margins included) against the body box, but those mounted on the body."""
    box_min, box_max = model.body_box()
    exempt = set(model.body_exempt_capsules())
    return any(
        segment_box_distance_m(c.a_m, c.b_m, box_min, box_max) < c.radius_m
        for c in caps
        if c.name not in exempt
    )


def _self_collision(model: ArmModel, caps: list[Capsule]) -> bool:
    """Stick, tool or hand against links 1-3, using the bare link envelopes (no margin)."""
    by_name = {c.name: c for c in caps}
    margin = model.profile.arm.link_margin_m
    for near, link in _SELF_PAIRS:
        a, b = by_name.get(near), by_name.get(link)
        if a is None or b is None:
            continue
        ra = a.radius_m - (0.0 if a.part is Part.STICK else margin)
        rb = b.radius_m - margin
        if segment_segment_distance_m(a.a_m, a.b_m, b.a_m, b.b_m) < ra + rb:
            return True
    return False


@dataclass(frozen=True, eq=False)
class _Attempt:
    reason: ReachReason
    q: np.ndarray
    position_error_m: float
    sigma_min: float = float("nan")


def solve_cell(
    model: ArmModel,
    target_m: np.ndarray,
    seed: np.ndarray,
    settings: ReachSettings,
    check_step: bool = True,
) -> _Attempt:
    """IK for one cell centre from one seed, with the acceptance checks of the table."""
    r = model.ik_tip(target_m, seed)
    if not r.converged:
        reason = (
            ReachReason.JOINT_LIMITS
            if r.reason is IKStatus.JOINT_LIMITS
            else ReachReason.IK_NOT_CONVERGED
        )
        return _Attempt(reason, r.q, r.position_error_m)
    sigma = float(np.linalg.svd(model.tip_jacobian(r.q), compute_uv=False)[-1])
    step = float(np.max(np.abs(model.joint_delta(seed, r.q))))
    if check_step and step > settings.max_joint_step_rad:
        return _Attempt(ReachReason.JOINT_JUMP, r.q, r.position_error_m, sigma)
    if sigma < settings.min_singular_value:
        return _Attempt(ReachReason.SINGULAR, r.q, r.position_error_m, sigma)
    caps = model.collision_capsules(r.q)
    if _body_collision(model, caps):
        return _Attempt(ReachReason.BODY_COLLISION, r.q, r.position_error_m, sigma)
    if _self_collision(model, caps):
        return _Attempt(ReachReason.SELF_COLLISION, r.q, r.position_error_m, sigma)
    return _Attempt(ReachReason.IN_REACH, r.q, r.position_error_m, sigma)


def _nearest_cells(grid: GridSpec, p_m: np.ndarray) -> list[Index]:
    """All cells, nearest centre to ``p_m`` first (ties broken by index)."""
    return sorted(
        grid.indices(),
        key=lambda i: (float(np.linalg.norm(np.asarray(grid.center_m(i)) - p_m)), i),
    )


def compute_reach(
    model: ArmModel,
    grid: GridSpec,
    q_start: np.ndarray,
    settings: ReachSettings | None = None,
) -> ReachMap:
    """The per-cell IK table of ``grid``, on the IK branch of ``q_start`` (rad).

    The walk starts at the cell whose centre is nearest to the tip at ``q_start``, seeded from
    ``q_start`` (any joint step allowed for this first cell); if that cell is out of reach the
    next nearest cells are tried from ``q_start`` until one is solved. Cells the walk never
    tried (every neighbour out of reach) are tried once from the nearest solved cell so their
    reason is honest; one that converges there is still left out (reason ``NOT_CONNECTED``):
    the table has no continuous path to it. Deterministic.
    """
    settings = settings or ReachSettings()
    q_start = np.asarray(q_start, dtype=float)
    p_tip = model.fk_tip(q_start)[:3, 3]
    order = _nearest_cells(grid, p_tip)
    solved: dict[Index, _Attempt] = {}
    failed: dict[Index, _Attempt] = {}
    tried: dict[Index, set[Index]] = {}

    start = order[0]
    queue: deque[Index] = deque()
    for idx in order:
        a = solve_cell(model, np.asarray(grid.center_m(idx)), q_start, settings, False)
        if a.reason is ReachReason.IN_REACH:
            start = idx
            solved[idx] = a
            queue.append(idx)
            break
        failed[idx] = a

    while queue:
        current = queue.popleft()
        for n in grid.neighbours6(current):
            if n in solved:
                continue
            seen = tried.setdefault(n, set())
            if current in seen:
                continue
            # The new solved neighbour first, then any other solved neighbour not yet tried.
            seeds = [current] + [
                m for m in grid.neighbours6(n) if m in solved and m not in seen and m != current
            ]
            target = np.asarray(grid.center_m(n))
            for s in seeds:
                seen.add(s)
                a = solve_cell(model, target, solved[s].q, settings)
                if a.reason is ReachReason.IN_REACH:
                    solved[n] = a
                    failed.pop(n, None)
                    queue.append(n)
                    break
                prev = failed.get(n)
                if prev is None or a.position_error_m < prev.position_error_m:
                    failed[n] = a

    cells: dict[Index, CellReach] = {}
    solved_list = list(solved)
    for idx in grid.indices():
        if idx in solved:
            a = solved[idx]
        elif idx in failed:
            a = failed[idx]
        elif solved_list:
            c = np.asarray(grid.center_m(idx))
            near = min(
                solved_list,
                key=lambda i: (float(np.linalg.norm(np.asarray(grid.center_m(i)) - c)), i),
            )
            a = solve_cell(model, c, solved[near].q, settings, False)
            if a.reason is ReachReason.IN_REACH:
                a = _Attempt(ReachReason.NOT_CONNECTED, a.q, a.position_error_m, a.sigma_min)
        else:
            a = _Attempt(ReachReason.NOT_CONNECTED, q_start, float("nan"))
        q = a.q.copy() if a.reason is ReachReason.IN_REACH else None
        cells[idx] = CellReach(idx, a.reason, q, a.position_error_m, a.sigma_min)
    return ReachMap(
        grid=grid,
        start_index=start,
        cells=MappingProxyType(cells),
        settings=settings,
    )
