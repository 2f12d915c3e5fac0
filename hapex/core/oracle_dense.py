"""The upper-bound oracle: for cells the candidate directions cannot probe even with full
knowledge of the world, is there *any* stick direction (a dense set over the hemisphere facing
the grid), any launch and any IK branch that probes them, and if not, why (simulated worlds
only; ``hapex bench oracle --dense``, never the runtime).

For one cell ``t`` and one direction ``d`` (the stick axis; the roll is free, and with the
stick on joint 6's axis the roll is joint 6 alone), every launch is tried: a truly free face
neighbour connected to the near face, or the point in front of a nearest-layer cell, the step
allowed by the probe rule. Each (direction, launch) pair ends at the first check it fails, in
this order (:class:`Stage`):

1. the tool alone (stick, sensor, handle and the hand, link 6, all on the stick's axis)
   placed along the probe line meets a truly occupied cell (only the target open to the stick);
2. IK at the launch from several seeds (the candidate directions' reach-table solutions at
   that cell, the ready and home poses, seeded random configurations) does not converge, or
   converges only past joint 2's or 3's limits;
3. every converged solution fails the reach table's acceptance (singular, the robot body, the
   arm folding onto itself);
4. the probe line (:func:`hapex.core.approach.check_line`: IK along it, the arm and tool clear
   of the truly occupied cells) is refused from every accepted solution;
5. probe-able.

A cell's verdict is the furthest stage any pair reached, with the count of pairs per stage: a
cell whose pairs all end at stage 2 is beyond the arm at every direction whose tool fits.
Pure and synchronous.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import numpy as np

from hapex.core.approach import check_line
from hapex.core.collision import CollisionScene
from hapex.core.directions import Direction
from hapex.core.grid import GridSpec, Index
from hapex.core.kinematics import Capsule, Part
from hapex.core.probe_options import ProbeRule, above_launch, above_point, front_point
from hapex.core.reach import ReachReason, ReachSettings, solve_cell


class Stage(IntEnum):
    """How far a (direction, launch) pair got; higher is further."""

    RULE = 0
    TOOL = 1
    NO_IK = 2
    JOINT_LIMITS = 3
    ACCEPTANCE = 4
    LINE = 5
    PROBEABLE = 6

    @property
    def text(self) -> str:
        return _TEXT[self]


_TEXT = {
    Stage.RULE: "the probe rule refuses every launch",
    Stage.TOOL: "the tool (stick, sensor, handle, hand) meets an obstacle",
    Stage.NO_IK: "no IK: the arm does not put the tip at the launch with that stick axis",
    Stage.JOINT_LIMITS: "IK only past joint 2's or 3's limits",
    Stage.ACCEPTANCE: "IK, but singular, against the robot body or folded onto itself",
    Stage.LINE: "the probe line is refused (arm against an obstacle, reach or singularity)",
    Stage.PROBEABLE: "probe-able",
}


def hemisphere_directions(step_deg: float = 10.0) -> list[Direction]:
    """Stick directions facing the grid (+x): pitch -40..90 and yaw -90..90 in ``step_deg``
    steps, straight down once."""
    out: list[Direction] = []
    pitches = np.arange(-40.0, 90.0 + 1e-9, step_deg)
    yaws = np.arange(-90.0, 90.0 + 1e-9, step_deg)
    for p in pitches:
        for y in yaws if p < 90.0 else [0.0]:
            out.append(Direction(float(p), float(y)))
    return out


class _AtRotation:
    """An arm model whose IK holds the stick axis of ``rotation`` (a candidate direction
    without building a model of it); everything else is the model's."""

    def __init__(self, model: Any, rotation: np.ndarray) -> None:
        self._m = model
        self._R = rotation

    def ik_tip(self, p_base_m: np.ndarray, q_seed: np.ndarray, **kw: Any) -> Any:
        kw.setdefault("rotation", self._R)
        return self._m.ik_tip(p_base_m, q_seed, **kw)

    def exploring_rotation(self) -> np.ndarray:
        return self._R.copy()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._m, name)


@dataclass(frozen=True)
class CellVerdict:
    cell: Index
    stage: Stage
    # (direction, launch or None = front) of a probe found, when probe-able.
    how: tuple[Direction, Index | None] | None
    pairs: dict[Stage, int]
    # The furthest failure's detail (the line check's, or the IK's position error).
    detail: str = ""


@dataclass(frozen=True)
class DenseSettings:
    step_deg: float = 10.0
    random_seeds: int = 3
    tool_samples: int = 7


def _tool_capsules(model: Any, q: np.ndarray) -> list[tuple[str, Part, float, float, float]]:
    """The parts on the stick's axis (stick, sensor, handle, hand) as (name, part, from, to,
    radius) along the axis behind the tip (metres)."""
    T = np.asarray(model.fk_tip(q))
    R, p = T[:3, :3], T[:3, 3]
    z = R[:, 2]
    out = []
    for c in model.collision_capsules(q):
        a = np.asarray(c.a_m) - p
        b = np.asarray(c.b_m) - p
        off = max(
            float(np.linalg.norm(a - np.dot(a, z) * z)), float(np.linalg.norm(b - np.dot(b, z) * z))
        )
        if off < 1e-6:
            out.append((c.name, c.part, -float(np.dot(a, z)), -float(np.dot(b, z)), c.radius_m))
    return out


def dense_verdicts(
    model: Any,
    grid: GridSpec,
    occupied: frozenset[Index],
    free: frozenset[Index],
    cells: Iterable[Index],
    rule: ProbeRule,
    body_min_m: Sequence[float],
    body_max_m: Sequence[float],
    seeds: Sequence[np.ndarray],
    seeds_at: dict[Index, list[np.ndarray]] | None = None,
    settings: DenseSettings | None = None,
) -> list[CellVerdict]:
    """The verdict of each cell over :func:`hemisphere_directions` (see the module).
    ``seeds``: IK seeds for every launch (ready, home); ``seeds_at``: more per launch cell
    (the candidate directions' reach-table solutions there)."""
    s = settings or DenseSettings()
    scene = CollisionScene(
        grid,
        body_min_m,
        body_max_m,
        stick_parts=("stick",),
        body_exempt=model.body_exempt_capsules(),
    )
    scene.sync_free(i for i in grid.indices() if i not in occupied)
    tool = _tool_capsules(model, np.asarray(seeds[0]))
    rng = np.random.default_rng(0)
    lo, hi = np.asarray(model.lower_rad, float), np.asarray(model.upper_rad, float)
    lo, hi = np.where(np.isinf(lo), -np.pi, lo), np.where(np.isinf(hi), np.pi, hi)
    randoms = [rng.uniform(lo, hi) for _ in range(s.random_seeds)]
    dirs = hemisphere_directions(s.step_deg)
    return [
        _verdict(model, grid, scene, free, t, rule, dirs, tool, seeds, seeds_at, randoms)
        for t in cells
    ]


def _launches(
    grid: GridSpec, free: frozenset[Index], t: Index, from_above: bool
) -> list[tuple[Index | None, Any]]:
    out: list[tuple[Index | None, Any]] = [
        (n, np.asarray(grid.center_m(n), float)) for n in grid.neighbours6(t) if n in free
    ]
    if t[2] == 0:
        out.append((None, front_point(grid, t)))
    if from_above and t[1] == grid.shape[1] - 1:
        out.append((above_launch(grid, t), above_point(grid, t)))
    return out


def _verdict(
    model: Any,
    grid: GridSpec,
    scene: CollisionScene,
    free: frozenset[Index],
    t: Index,
    rule: ProbeRule,
    dirs: list[Direction],
    tool: list[tuple[str, Part, float, float, float]],
    seeds: Sequence[np.ndarray],
    seeds_at: dict[Index, list[np.ndarray]] | None,
    randoms: list[np.ndarray],
) -> CellVerdict:
    center = np.asarray(grid.center_m(t), float)
    pairs: dict[Stage, int] = {}
    best, detail = Stage.RULE, ""
    for d in dirs:
        R = d.rotation()
        z = R[:, 2]
        at = _AtRotation(model, R)
        for n, p_n in _launches(grid, free, t, rule.from_above):
            stage, why, _q = _pair(at, scene, t, n, p_n, center, z, rule, tool, seeds, seeds_at,
                                   randoms)  # fmt: skip
            pairs[stage] = pairs.get(stage, 0) + 1
            if stage > best:
                best, detail = stage, why
            if stage is Stage.PROBEABLE:
                return CellVerdict(t, stage, (d, n), pairs, why)
    return CellVerdict(t, best, None, pairs, detail)


def _tool_fits(
    scene: CollisionScene,
    t: Index,
    p_from: np.ndarray,
    p_to: np.ndarray,
    z: np.ndarray,
    tool: list[tuple[str, Part, float, float, float]],
    samples: int = 7,
) -> bool:
    for k in range(samples):
        p = p_from + (p_to - p_from) * k / (samples - 1)
        caps = [Capsule(name, part, p - a * z, p - b * z, r) for name, part, a, b, r in tool]
        if scene.check_open(caps, {t}).collides:
            return False
    return True


def _pair(
    at: _AtRotation,
    scene: CollisionScene,
    t: Index,
    n: Index | None,
    p_n: np.ndarray,
    center: np.ndarray,
    z: np.ndarray,
    rule: ProbeRule,
    tool: list[tuple[str, Part, float, float, float]],
    seeds: Sequence[np.ndarray],
    seeds_at: dict[Index, list[np.ndarray]] | None,
    randoms: list[np.ndarray],
) -> tuple[Stage, str, np.ndarray | None]:
    if not rule.allows(z, center - p_n):
        return Stage.RULE, "", None
    if not _tool_fits(scene, t, p_n, center, z, tool):
        return Stage.TOOL, "", None
    key = n if n is not None and n in (seeds_at or {}) else t
    candidates = list((seeds_at or {}).get(key, [])) + list(seeds) + randoms
    best, detail = Stage.NO_IK, ""
    settings = ReachSettings()
    tried: list[np.ndarray] = []
    for seed in candidates:
        a = solve_cell(at, p_n, np.asarray(seed, float), settings, check_step=False)  # type: ignore[arg-type]
        if a.reason is ReachReason.IK_NOT_CONVERGED:
            if best is Stage.NO_IK:
                detail = f"closest {a.position_error_m * 1000:.0f} mm off"
            continue
        if a.reason is ReachReason.JOINT_LIMITS:
            if best < Stage.JOINT_LIMITS:
                best, detail = Stage.JOINT_LIMITS, f"{a.position_error_m * 1000:.0f} mm off"
            continue
        if a.reason is not ReachReason.IN_REACH:
            if best < Stage.ACCEPTANCE:
                best, detail = Stage.ACCEPTANCE, a.reason.value
            continue
        if any(float(np.max(np.abs(at.joint_delta(a.q, q)))) < 1e-3 for q in tried):
            continue  # the same solution from another seed
        tried.append(a.q)
        chk = check_line(at, scene, a.q, center, frozenset({t}))
        if chk.ok:
            return Stage.PROBEABLE, "", a.q
        best, detail = Stage.LINE, chk.detail
    return best, detail, None
