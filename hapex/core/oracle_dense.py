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
2. the arm's length (:class:`ArmLength`): joint 6's origin, on the stick's axis a fixed
   distance behind the tip, would be farther from joint 2 than the links between them reach
   whatever the joints (so no IK from any seed; none is tried);
3. IK at the launch from several seeds (the candidate directions' reach-table solutions at
   that cell, the ready and home poses, seeded random configurations) does not converge, or
   converges only past joint 2's or 3's limits (the detail: the closest the tip came);
4. every converged solution fails the reach table's acceptance (singular, the robot body, the
   arm folding onto itself);
5. the probe line (:func:`hapex.core.approach.check_line`: IK along it, the arm and tool clear
   of the truly occupied cells) is refused from every accepted solution;
6. probe-able.

A cell's verdict is the furthest stage any pair reached, with the count of pairs per stage: a
cell whose pairs all end at stage 2 is beyond the arm's length at every direction whose tool
fits (a proof); one whose pairs end at stage 3 had no IK from any seed tried (evidence).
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
    ARM_LENGTH = 2
    NO_IK = 3
    JOINT_LIMITS = 4
    ACCEPTANCE = 5
    LINE = 6
    PROBEABLE = 7

    @property
    def text(self) -> str:
        return _TEXT[self]


_TEXT = {
    Stage.RULE: "the probe rule refuses every launch",
    Stage.TOOL: "the tool (stick, sensor, handle, hand) meets an obstacle",
    Stage.ARM_LENGTH: "beyond the arm's length: joint 6 farther from joint 2 than the links reach",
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


# A pair is beyond the arm's length only this far past the bound (IK's tolerance is far below).
ARM_LENGTH_MARGIN_M = 1e-3


@dataclass(frozen=True)
class ArmLength:
    """Where no joint angles can put the tip: joint 6's origin lies on the stick's axis
    ``behind_tip_m`` behind the tip, and at most ``radius_m`` from ``centre_m`` (joint 2's
    origin is at a fixed distance from joint 1's axis and height along it, and joints 3-6's
    origins are fixed offsets apart: their lengths summed, plus that distance, bound it about
    the shoulder, the point of joint 1's axis level with joint 2)."""

    centre_m: tuple[float, float, float]
    radius_m: float
    behind_tip_m: float

    def wrist_distance_m(self, p_tip_m: np.ndarray, axis: np.ndarray) -> float:
        """How far from ``centre_m`` joint 6's origin would be with the tip at ``p_tip_m`` and
        the stick along ``axis`` (unit, pointing out of the tip)."""
        wrist = np.asarray(p_tip_m, float) - self.behind_tip_m * np.asarray(axis, float)
        return float(np.linalg.norm(wrist - np.asarray(self.centre_m)))

    def beyond(self, p_tip_m: np.ndarray, axis: np.ndarray) -> bool:
        return self.wrist_distance_m(p_tip_m, axis) > self.radius_m + ARM_LENGTH_MARGIN_M


def arm_length(model: Any) -> ArmLength | None:
    """The model's :class:`ArmLength`; None when joint 6's origin is not on the stick's axis
    (then the bound does not hold)."""
    q = np.zeros(6)
    o = np.asarray(model.joint_origins_m(q), float)
    T = np.asarray(model.fk_tip(q))
    tip, z = T[:3, 3], T[:3, 2]
    w = tip - o[5]
    behind = float(w @ z)
    if float(np.linalg.norm(w - behind * z)) > 1e-9:
        return None
    a1 = np.asarray(model.tip_jacobian(q))[3:, 0]
    a1 = a1 / float(np.linalg.norm(a1))
    r = o[1] - o[0]
    centre = o[0] + float(r @ a1) * a1
    radius = float(np.linalg.norm(o[1] - centre)) + sum(
        float(np.linalg.norm(o[k + 1] - o[k])) for k in range(1, 5)
    )
    return ArmLength((float(centre[0]), float(centre[1]), float(centre[2])), radius, behind)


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
    # End a pair at the arm's length before any IK (off: every pair whose tool fits is tried).
    use_arm_length: bool = True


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
    reach = arm_length(model) if s.use_arm_length else None
    return [
        _verdict(model, grid, scene, free, t, rule, dirs, tool, seeds, seeds_at, randoms, reach)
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
    reach: ArmLength | None = None,
) -> CellVerdict:
    center = np.asarray(grid.center_m(t), float)
    pairs: dict[Stage, int] = {}
    best, detail, gap = Stage.RULE, "", np.inf
    for d in dirs:
        R = d.rotation()
        z = R[:, 2]
        at = _AtRotation(model, R)
        for n, p_n in _launches(grid, free, t, rule.from_above):
            stage, why, _q, g = _pair(at, scene, t, n, p_n, center, z, rule, tool, seeds,
                                      seeds_at, randoms, reach)  # fmt: skip
            pairs[stage] = pairs.get(stage, 0) + 1
            # The furthest stage; within it the pair that came closest (the least gap).
            if stage > best or (stage == best and g < gap):
                best, detail, gap = stage, why, g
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
    reach: ArmLength | None = None,
) -> tuple[Stage, str, np.ndarray | None, float]:
    """(stage, detail, the joints of a probe found, the gap): at the arm's length how far
    joint 6 would be past the bound, at IK the closest the tip came (metres; 0 otherwise)."""
    if not rule.allows(z, center - p_n):
        return Stage.RULE, "", None, 0.0
    if not _tool_fits(scene, t, p_n, center, z, tool):
        return Stage.TOOL, "", None, 0.0
    if reach is not None and reach.beyond(p_n, z):
        d = reach.wrist_distance_m(p_n, z)
        why = f"joint 6 would be {d:.3f} m from the shoulder, the links reach "
        why += f"{reach.radius_m:.3f} m"
        return Stage.ARM_LENGTH, why, None, d - reach.radius_m
    key = n if n is not None and n in (seeds_at or {}) else t
    candidates = list((seeds_at or {}).get(key, [])) + list(seeds) + randoms
    best, detail = Stage.NO_IK, ""
    settings = ReachSettings()
    tried: list[np.ndarray] = []
    closest = {Stage.NO_IK: np.inf, Stage.JOINT_LIMITS: np.inf}
    for seed in candidates:
        a = solve_cell(at, p_n, np.asarray(seed, float), settings, check_step=False)  # type: ignore[arg-type]
        if a.reason in (ReachReason.IK_NOT_CONVERGED, ReachReason.JOINT_LIMITS):
            st = Stage.NO_IK if a.reason is ReachReason.IK_NOT_CONVERGED else Stage.JOINT_LIMITS
            closest[st] = min(closest[st], a.position_error_m)
            if best <= st:
                best = st
                detail = f"closest {closest[st] * 1000:.0f} mm off"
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
            return Stage.PROBEABLE, "", a.q, 0.0
        best, detail = Stage.LINE, chk.detail
    return best, detail, None, float(closest.get(best, 0.0))
