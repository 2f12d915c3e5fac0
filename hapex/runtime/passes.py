"""Exploration grouped by stick direction: the stick's direction is chosen per probe, and probes
are made in groups of one direction so that reorientation does not eat the time.

The stick trails behind its tip, so every occupied or unreachable cell shadows the cells behind
it from one direction; from another (from above, from a side, tilted) the shadows fall
elsewhere. Each candidate direction (the profile's ``[tool]`` orientation and
``extra_orientations_deg``) has its reach table, computed before the arm moves.

The loop, on the shared map:

1. Among the directions, nearest first to the current one (the cheapest reorientation: the
   current direction itself, then by the time the turn's joint move takes from where the arm
   is to the direction's pose at the near-face cell it can enter by,
   :mod:`hapex.core.turn_cost`; by the stick's axis angle before the first group), take
   the first that has a possible probe with what is known now
   (:func:`hapex.core.probe_options.probeable_cells`: probe rule, IK at that direction, the
   straight line clear of everything not known free).
2. Leave the grid through known-free cells, turn the tool in free space in front of it (the
   joint path checked the whole way), re-enter and explore with the planner at that direction
   (the same direction as the last group's: on from where the tip is).
3. Repeat until no direction has a possible probe. A direction whose group classified nothing
   is not tried again until the map learns something.
4. Then the through probes (:mod:`hapex.core.probe_through`, ``[grid] through_probes``): the
   direction with a probe whose stick, and only the stick, crosses the fewest cells not known
   yet, nearest first among equals, for its probes across that many
   (:func:`hapex.runtime.direction_order.next_through`); after each such group, back to 1
   (what it learned may open ordinary probes).

5. Then the last check (:mod:`hapex.runtime.final_check`, ``[grid] final_check``): every
   probe still possible on the map, at every direction from every launch, is made, round
   after round until one changes nothing; when it classified a cell, back to 1.

Only then does a cell get its final not-reached state: out of reach (no direction reaches it),
or blocked (no direction gives a safe probe with all that is known at the end, not even a
through probe, or the one it gives could not be made; ``enclosed`` when walled in). The
probe rule is the profile's unless one is given; with a single direction this is the
explorer's single run under that rule.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from dataclasses import dataclass, fields

from hapex.core.grid import CellState, GridSpec, Index
from hapex.core.kinematics import ArmModel
from hapex.core.map import ExplorationMap, MapChange, Reason
from hapex.core.planners.base import Planner
from hapex.core.probe_options import DirectionTable, ProbeRule, RefusalCache, tool_rule
from hapex.core.probe_through import ThroughCache
from hapex.core.reach import ReachMap
from hapex.runtime.direction_order import Choice, next_direction, next_through
from hapex.runtime.explorer import Explorer, ExploreResult, Observer
from hapex.runtime.final_check import FinalCheck, final_check, revision
from hapex.runtime.inside_turn import leave_turning, turn_inside_towards
from hapex.runtime.offload import off_loop
from hapex.runtime.probe_left import probe_what_is_left
from hapex.runtime.rig import Rig


@dataclass(frozen=True)
class Pass:
    model: ArmModel
    reach: ReachMap

    @property
    def in_reach(self) -> frozenset[Index]:
        return frozenset(i for i in self.reach.grid.indices() if self.reach.is_in_reach(i))

    @property
    def table(self) -> DirectionTable:
        return DirectionTable(self.model, self.reach)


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
    journal: Callable[[MapChange], None] | None,
    observer: Observer | None,
    blend: bool,
    on_explorer: Callable[[Explorer], None] = lambda e: None,
    rule: ProbeRule | None = None,
    max_groups: int = 64,
) -> ExploreResult:
    """Explore in groups by direction on the shared map; return the merged result (map
    complete). ``rule``: the probe rule, the profile's (:func:`tool_rule`) by default."""
    if rule is None:
        rule = tool_rule(rig.profile.tool, rig.profile.grid.above_known_free)
    results: list[ExploreResult] = []
    reach_all = frozenset().union(*(p.in_reach for p in passes))
    explorer: Explorer | None = None
    current: int | None = None
    exhausted: dict[int, int] = {}
    # The scene's obstacles only ever become free during a run, so a refused line stays
    # refused until a cell it hit is freed.
    cache: RefusalCache = {}
    tables = [p.table for p in passes]

    def group_explorer(reach: ReachMap, reachable_later: frozenset[Index]) -> Explorer:
        """The explorer of one direction group on the shared map, under the run's rule."""
        made = Explorer(
            rig,
            grid,
            make_planner(),
            reach,
            cells=cells,
            journal=journal,
            observer=observer,
            blend=blend,
            final=False,
            reachable_later=reachable_later,
        )
        made.probe_rule = rule
        made.turn_via = tuple(tables)
        # A resumed map may hold a candidate set its last free cell resolved before the kill.
        made.place_candidates()
        return made

    def make_explorer(j: int) -> Explorer:
        return group_explorer(passes[j].reach, reach_all)

    def orient(j: int) -> None:
        use_orientation(rig, passes[j].model)

    def turn_towards(ex: Explorer, k: int) -> Callable[[Index], Awaitable[bool]]:
        async def turn(launch: Index) -> bool:
            ok, via = await turn_inside_towards(ex, tables, k, launch, orient, make_explorer)
            if via is not None:
                results.append(via)
            return ok

        return turn

    async def to_direction(k: int) -> Explorer | None:
        """The explorer of a group at direction ``k`` (the rig turned to it): on from where
        the tip is when the last group's was ``k`` too (what it learned opened more probes
        there), without leaving the grid and entering it again; else the tip out of the grid
        first (turning inside it when no path at this direction leads out). None when it
        could not leave."""
        nonlocal explorer
        inside = explorer is not None and explorer.current is not None
        stay = inside and k == current
        if inside and not stay and explorer is not None and not await explorer.leave_grid():
            assert current is not None
            out, via = await leave_turning(explorer, tables, current, orient, make_explorer)
            if via is not None:
                results.append(via)
            if not out:
                explorer.result.refusals.append("could not leave the grid to turn the tool")
                return None
        use_orientation(rig, passes[k].model)
        last = explorer
        explorer = make_explorer(k)
        if stay and last is not None:
            explorer.current = last.current
            if hasattr(last, "_last_moved"):
                explorer._last_moved = last._last_moved  # the way back off a force at rest
        explorer.announce_pass_done = False
        explorer.enter_mid_face = results != []
        explorer.status.phase = f"direction {k + 1} of {len(passes)}"
        on_explorer(explorer)
        return explorer

    # The through probes (the stick let through unknown cells) come only once no direction
    # has an ordinary probe left, one group at a time: what each teaches may open ordinary
    # probes again.
    # Per direction: turns inside the grid whose probe was then refused (probe_left.py).
    refused_turns: dict[int, dict[tuple[Index, Index], int]] = {}
    through_cache: ThroughCache = {}
    through_exhausted: dict[int, tuple[int, int]] = {}
    suspect: set[Index] = set()
    final_at = -1  # the map's revision when the last check last ran

    async def final_round() -> bool:
        """The last check (:mod:`hapex.runtime.final_check`) once the groups have nothing left
        (not again while the map is the same); True when it classified a cell: the groups
        then go on, since what it learned may open more."""
        nonlocal final_at, current
        if explorer is None or not rig.profile.grid.final_check or revision(cells) == final_at:
            return False
        checked: list[Explorer] = []

        async def to_direction_final(k: int) -> Explorer | None:
            nonlocal current
            got = await to_direction(k)
            if got is not None:
                current = k
                checked.append(got)
            return got

        fc = FinalCheck(
            rig, grid, tables, cells, rule, cache, to_direction_final, turn_towards,
        )  # fmt: skip
        t0 = rig.clock.now_s()
        possible, learned = await final_check(fc)
        final_at = revision(cells)
        results.extend(ex.result for ex in checked)
        if checked:
            checked[-1].result.final_possible += possible
            checked[-1].result.final_learned += learned
            checked[-1].result.final_time_s += rig.clock.now_s() - t0
        return learned > 0

    for _group in range(max_groups):
        # Up to seconds of planning with the arm at rest: off the loop on the real clock.
        q_now = rig.executor.measured_q()  # on the loop: planning threads never read the arm
        choice = Choice(rig, grid, passes, cells, rule, current, q_now)
        k = await off_loop(rig.clock, next_direction, choice, exhausted, cache)
        through = False
        cross = (0, 0)  # a through group's probes cross more than cross[0], at most cross[1] cells
        if k is None and rig.profile.grid.through_probes:
            through = True
            found = await off_loop(
                rig.clock, next_through, choice, through_exhausted, through_cache,
                frozenset(suspect) | cells.candidate_cells(),
            )  # fmt: skip
            if found is not None:
                k, cross = found[0], (found[1], found[2])
        if k is None:
            if await final_round():
                continue
            break
        p = passes[k]
        if await to_direction(k) is None:
            break
        before = cells.unknown_count
        assert explorer is not None
        try:
            if through:
                explorer.status.phase += ", through probes"
                await probe_what_is_left(
                    explorer, rig, grid, p, cells, rule, cache, turn=turn_towards(explorer, k),
                    through=(k, through_cache, suspect), cross=cross,
                    refused_turns=refused_turns.setdefault(k, {}),
                )  # fmt: skip
                results.append(explorer.result)
            else:
                results.append(await explorer.run())
                await probe_what_is_left(
                    explorer, rig, grid, p, cells, rule, cache, turn=turn_towards(explorer, k),
                    refused_turns=refused_turns.setdefault(k, {}),
                )  # fmt: skip
            explorer._notify("pass done")
        except BaseException:
            if not any(r is explorer.result for r in results):
                results.append(explorer.result)
            raise
        current = k
        if cells.unknown_count == before:
            version = cells.grid.cell_count - cells.unknown_count
            if through:
                through_exhausted[k] = (version, cross[1])
            else:
                exhausted[k] = version
    if explorer is None:
        # Nothing could be probed at all: still give every cell its state.
        explorer = group_explorer(passes[0].reach, frozenset())
        on_explorer(explorer)
    # The last word on every cell still unknown.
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
    merged.line_path_m = rig.executor.line_path_m
    return merged
