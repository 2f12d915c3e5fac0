"""Coverage planners, chosen by name (``--planner``)."""

from __future__ import annotations

from hapex.core.grid import GridSpec
from hapex.core.planners.base import Planner, Step, merge_segments
from hapex.core.planners.compact import CompactPlanner
from hapex.core.planners.neural import NeuralPlanner
from hapex.core.planners.random_walk import RandomPlanner
from hapex.core.planners.sweep import SweepPlanner
from hapex.errors import UserError

PLANNERS: dict[str, type[Planner]] = {
    CompactPlanner.name: CompactPlanner,
    RandomPlanner.name: RandomPlanner,
    NeuralPlanner.name: NeuralPlanner,
    SweepPlanner.name: SweepPlanner,
}


def planner_names() -> list[str]:
    return list(PLANNERS)


def make_planner(name: str, grid: GridSpec, seed: int = 0) -> Planner:
    """The planner called ``name`` over ``grid``; :class:`UserError` for an unknown name."""
    try:
        cls = PLANNERS[name]
    except KeyError:
        raise UserError(f"unknown planner {name!r} (available: {', '.join(PLANNERS)})") from None
    return cls(grid, seed)


__all__ = ["PLANNERS", "Planner", "Step", "make_planner", "merge_segments", "planner_names"]
