"""Exploration in passes, one per exploring orientation of the tool.

The stick trails behind its tip, so every occupied or unreachable cell shadows the cells behind
it: their probe would drag the stick through space not known free. Each further pass, with the
tool turned another way (``[tool] extra_orientations_deg`` in the profile), leaves the grid,
turns the tool in free space in front of it, re-enters and explores what the passes before could
not. Only after the last pass does a cell get its final not-reached state: out of reach
(no orientation reaches it) or blocked (no safe approach from any orientation).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields

from hapex.core.grid import CellState, GridSpec, Index
from hapex.core.kinematics import ArmModel
from hapex.core.map import Classification, ExplorationMap, Reason
from hapex.core.planners.base import Planner
from hapex.core.reach import ReachMap
from hapex.runtime.explorer import Explorer, ExploreResult, Observer
from hapex.runtime.rig import Rig


@dataclass(frozen=True)
class Pass:
    model: ArmModel
    reach: ReachMap

    @property
    def in_reach(self) -> frozenset[Index]:
        return frozenset(i for i in self.reach.grid.indices() if self.reach.is_in_reach(i))


def use_orientation(rig: Rig, model: ArmModel) -> None:
    """Make ``model`` (its exploring orientation) the one the rig moves with."""
    rig.model = model
    rig.executor.model = model
    rig.executor.rotation_ref = model.exploring_rotation()


def merge_results(map_: ExplorationMap, results: list[ExploreResult]) -> ExploreResult:
    out = ExploreResult(map_)
    for r in results:
        for f in fields(ExploreResult):
            if f.name == "map":
                continue
            a, b = getattr(out, f.name), getattr(r, f.name)
            if f.name == "max_overtravel_m":
                setattr(out, f.name, max(a, b))
            elif f.name == "stop":
                setattr(out, f.name, a or b)
            elif isinstance(a, list):
                a.extend(b)
            elif isinstance(a, int | float):
                setattr(out, f.name, a + b)
    return out


async def explore_passes(
    rig: Rig,
    grid: GridSpec,
    make_planner: Callable[[], Planner],
    passes: list[Pass],
    cells: ExplorationMap,
    journal: Callable[[Classification], None] | None,
    observer: Observer | None,
    blend: bool,
    on_explorer: Callable[[Explorer], None] = lambda e: None,
) -> ExploreResult:
    """Run every pass on the shared map; return the merged result (map complete)."""
    results: list[ExploreResult] = []
    later = frozenset().union(*(p.in_reach for p in passes[1:])) if len(passes) > 1 else frozenset()
    explorer: Explorer | None = None
    for k, p in enumerate(passes):
        last = k == len(passes) - 1
        if k > 0:
            assert explorer is not None
            if not await explorer.leave_grid():
                explorer.result.refusals.append("could not leave the grid for the next pass")
                break
            use_orientation(rig, p.model)
        explorer = Explorer(
            rig,
            grid,
            make_planner(),
            p.reach,
            cells=cells,
            journal=journal,
            observer=observer,
            blend=blend,
            final=False,
            reachable_later=later if not last else frozenset(),
        )
        explorer.enter_mid_face = k > 0
        on_explorer(explorer)
        try:
            results.append(await explorer.run())
        except BaseException:
            results.append(explorer.result)
            raise
    # The last word on every cell still unknown.
    assert explorer is not None
    reach_all = frozenset().union(*(p.in_reach for p in passes))
    first = passes[0].reach
    for idx in grid.indices():
        if cells.is_unknown(idx) and idx not in reach_all:
            reason = (
                Reason.ARM_COLLISION
                if "collision" in first.cells[idx].reason.value
                else Reason.NO_IK
            )
            explorer.classify(idx, CellState.OUT_OF_REACH, reason)
    explorer.finalize_unreached()
    for idx in list(cells.cells(CellState.UNKNOWN)):
        explorer.classify(idx, CellState.BLOCKED, Reason.NO_SAFE_APPROACH)
    explorer.status.phase = "done"
    explorer._notify("done")
    merged = merge_results(cells, results)
    merged.tool_path_m = rig.executor.tool_path_m
    return merged
