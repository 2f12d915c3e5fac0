"""The descent's safety rule watched on the simulated rig, at every firmware cycle of the mock
arm: while a prober is descending, the arm, tool and stick (at the arm's true joints, the
rig's current stick direction) touch no grid cell that the map at that cycle does not know free,
but for the cell the stick tip is in and the one below it, both in the column the tip descends
(the column's next cell, as the leg opens it); the columns are recorded per direction."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from hapex.core.collision import CollisionScene
from hapex.core.grid import CellState, Index
from hapex.runtime.rig import Rig


@dataclass
class DescentWatch:
    violations: list[str] = field(default_factory=list)
    cycles: int = 0  # firmware cycles checked during descents
    # (pitch, yaw) of the stick -> the columns its tip descended in
    columns: dict[tuple[float, float], set[tuple[int, int]]] = field(default_factory=dict)
    # cycles whose stick crossed a cell not known free inside the sweeps' coverage
    covered_cycles: int = 0


def watch_descents(rig: Rig, probers: list, watch: DescentWatch) -> None:  # type: ignore[type-arg]
    """Check every firmware cycle of ``rig``'s mock arm during a descent of any of
    ``probers`` (see module doc); findings go to ``watch``."""
    from hapex.runtime.probe_directions import direction_deg

    assert rig.sim is not None
    mock = rig.sim.mock
    grid = probers[0].grid
    cells = probers[0].map
    original = mock.firmware_cycle
    scenes: dict[tuple[int, int], CollisionScene] = {}

    def scene_now() -> CollisionScene:
        # The map as it is at this cycle (rebuilt whenever a cell has been classified).
        key = (len(cells.history()), id(rig.model))
        sc = scenes.get(key)
        if sc is None:
            lo, hi = rig.model.body_box()
            sc = CollisionScene(grid, lo, hi, body_exempt=rig.model.body_exempt_capsules())
            sc.sync_free(set(cells.cells(CellState.FREE)))
            scenes.clear()
            scenes[key] = sc
        return sc

    def cycle() -> None:
        original()
        if not any(p.status.phase == "descent" for p in probers):
            return
        watch.cycles += 1
        q = np.asarray(mock.true_positions_rad)
        model = rig.model
        tip = np.asarray(model.fk_tip(q)[:3, 3])
        tip_cell: Index | None = grid.index_of((float(tip[0]), float(tip[1]), float(tip[2])))
        allowed: frozenset[Index] = frozenset()
        top = grid.origin_m[2] + grid.shape[1] * grid.cell_size_m
        over = grid.index_of((float(tip[0]), float(tip[1]), top - 1e-6))
        if tip_cell is None and over is not None and tip[2] >= top:
            # Above the grid (a descent from over its top): the column's top cell is next.
            tip_cell = (over[0], over[1] + 1, over[2])
        if tip_cell is not None:
            # The tip's cell and the one below it in its column (the stick's sphere reaches
            # into the column's next cell before the tip's centre does).
            w, h, d = tip_cell
            allowed = frozenset({tip_cell, (w, h - 1, d)} & set(grid.indices()))
            watch.columns.setdefault(direction_deg(model), set()).add((w, d))
        caps = model.collision_capsules(q)
        rep = scene_now().check_open(caps, allowed)
        # The stick alone may cross space the prober's contactless sweeps proved free
        # (hapex.runtime.prober_fan): its true capsule's part in the cell covered.
        free = getattr(probers[0], "free", None)
        bad = [h for h in rep.hits if not _stick_covered(h, caps, free, grid)]
        if bad:
            where = f"cycle {mock.cycles}, tip {np.round(tip, 4)}"
            what = "; ".join(f"{h.capsule} with {h.obstacle}" for h in bad)
            watch.violations.append(f"{where}: {what}")
        elif rep.collides:
            watch.covered_cycles += 1

    mock.firmware_cycle = cycle  # type: ignore[method-assign]


def _stick_covered(hit, caps, free, grid) -> bool:  # type: ignore[no-untyped-def]
    """The stick's hit of a cell not allowed lies in space the sweeps cover (the true
    capsule's part inside the cell)."""
    if free is None or hit.capsule != "tool_stick" or isinstance(hit.obstacle, str):
        return False
    stick = next(c for c in caps if c.name == "tool_stick")
    s = grid.cell_size_m
    lo = np.asarray(grid.center_m(hit.obstacle)) - s / 2
    return bool(free.covers_capsule(stick.a_m, stick.b_m, stick.radius_m, lo, lo + s))


@lru_cache(maxsize=2)
def probe_passes(shape: tuple[int, int, int]) -> list:  # type: ignore[type-arg]
    """Every candidate stick direction of the sim profile on a grid of ``shape``, with its reach
    table (computed once for all the probe tests of a pytest run: ~10 s each on 6x6x4)."""
    from hapex.runtime.direction_setup import direction_passes
    from tests.simrig import grid, model, profile

    return direction_passes(profile(), grid(shape), model())


def pressed_prober(world, g, shape, launch: Index, target: Index):  # type: ignore[no-untyped-def]
    """A rig on ``world`` and the prober of its directions that may probe ``target`` from
    ``launch``, every other cell held free (the map and the collision scene); and ``press``,
    a coroutine that (inside ``async with rig``) brings the stick to ``launch`` and probes
    ``target``, returning the move's outcome, where the tip came to rest and whether the
    force is still over the thresholds there."""
    from hapex.core.map import ExplorationMap
    from hapex.runtime.motion import MoveKind
    from hapex.runtime.passes import use_orientation
    from hapex.runtime.probe_directions import DirectionalProber
    from tests.simrig import make_rig

    rig, clock = make_rig(world, g)
    dp = DirectionalProber(rig, g, probe_passes(shape), ExplorationMap(g))
    pr = next(p for p in dp.probers if p.rule_allows(launch, target) and launch in p.in_reach)
    for c in g.indices():
        if c != target:
            pr.classify(c, CellState.FREE)

    async def press():  # type: ignore[no-untyped-def]
        use_orientation(rig, pr.model)
        await pr.get_ready()
        assert await pr._go_to_cell(launch), pr.result.refusals[-5:]
        out = await pr._line(
            pr.center(target), pr.probe_speed_mps, MoveKind.PROBE, frozenset({target})
        )
        return out, rig.executor.tip_m(), rig.monitor.over_threshold

    return rig, clock, pr, press
