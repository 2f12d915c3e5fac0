"""What an explore run reports: the live status, the result, the abort, and which stops the
explorer recovers from itself."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from hapex.core.control import StopReason
from hapex.core.grid import GridSpec, Index
from hapex.core.map import ExplorationMap, Reason
from hapex.core.reach import ReachReason
from hapex.runtime.contact_figures import ContactFigures

Observer = Callable[["ExplorerStatus"], None]


@dataclass
class ExplorerStatus:
    """What the live view shows; updated as the run goes."""

    grid: GridSpec
    map: ExplorationMap
    current: Index | None = None
    target: Index | None = None
    phase: str = "starting"
    contacts: int = 0
    probes: int = 0
    sim_time_s: float = 0.0
    force_n: tuple[float, float, float] = (0.0, 0.0, 0.0)
    last_event: str = ""


@dataclass
class ExploreResult:
    map: ExplorationMap
    moves: int = 0  # probes that found a free cell
    bumps: int = 0  # probes that found an occupied cell
    transits: int = 0
    transit_cells: int = 0
    contacts: int = 0
    contacts_outside_target: int = 0
    # Probes whose stick crossed unknown cells (hapex.core.probe_through), the contacts they
    # ended on, and of those: placed at once (one candidate cell), kept as a candidate set, or
    # placed nowhere (no candidate); and the candidate sets placed later (all but one free).
    through_probes: int = 0
    through_contacts: int = 0
    through_placed: int = 0
    through_candidate_sets: int = 0
    through_unplaced: int = 0
    candidates_placed_later: int = 0
    # The last check before the last word (hapex.runtime.final_check): probes still possible
    # on the final map it found (each round's), the cells they classified, its simulated time.
    final_possible: int = 0
    final_learned: int = 0
    final_time_s: float = 0.0
    max_overtravel_m: float = 0.0
    contact_records: list[ContactFigures] = field(default_factory=list)
    deferred_retries: int = 0
    # fine settles on a move's planned end before a line passing as planned (bookkeeping.py)
    settles: int = 0
    refusals: list[str] = field(default_factory=list)
    stop: str | None = None
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    tool_path_m: float = 0.0
    # The straight lines the tip was moved along, each from where its move started to where
    # it came to rest (MotionExecutor.line_path_m): probes, transits as flown (straight on
    # past the planner's corners, hapex.core.transit_shortcut), leaving and entering the grid,
    # retracts. The tool's turns between directions are not lines and not in it.
    line_path_m: float = 0.0

    @property
    def grid_path_m(self) -> float:
        """The grid path of the explore-time budget (1.3 x grid path / probe speed): the lines
        the tip was moved along, as flown."""
        return self.line_path_m

    @property
    def grid_cell_path_m(self) -> float:
        """The planner's path counted in cells: one per probe, and each transit's cells
        between the planner's corners (a cell path, longer than the straight lines flown
        through the same corners)."""
        s = self.map.grid.cell_size_m
        return (self.moves + self.bumps + self.transit_cells) * s


class ExploreAborted(Exception):
    """The run stopped for a reason other than the map being complete."""

    def __init__(self, reason: StopReason, detail: str) -> None:
        super().__init__(f"{reason.value}: {detail}")
        self.reason = reason
        self.detail = detail


# Stops the explorer handles itself (the move is retracted and the cell classified or deferred);
# any other stop ends the run.
RECOVERABLE = frozenset(
    {
        StopReason.CONTACT,
        StopReason.COLLISION_PREDICTED,
        StopReason.SINGULARITY,
        StopReason.LATE_STEP,  # the move re-planned and carried on (motion/late.py)
    }
)

REACH_TO_REASON = {
    ReachReason.BODY_COLLISION: Reason.ARM_COLLISION,
    ReachReason.SELF_COLLISION: Reason.ARM_COLLISION,
}
