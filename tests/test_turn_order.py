"""Which direction the tool turns to next (issue 10, the explore time): by what the turn's joint
move costs, not by the stick's axis angle alone; and the same direction again goes on from
where the tip is."""

from __future__ import annotations

import asyncio
from types import SimpleNamespace

import numpy as np
import pytest
from simrig import make_rig, model, profile

from hapex.core.grid import CellState, GridSpec, Index
from hapex.core.map import ExplorationMap
from hapex.core.planners import make_planner
from hapex.core.rotation import rot_y, rot_z
from hapex.core.turn_cost import cheapest_turn, turn_s
from hapex.runtime import passes as passes_mod
from hapex.runtime.direction_order import turn_order
from hapex.runtime.direction_setup import probe_rule
from hapex.runtime.explorer import Explorer

SPEED = np.radians([36.0, 36.0, 36.0, 48.0, 48.0, 48.0])
G = GridSpec.placed((3, 1, 1), 0.06, 0.66, -0.04)


class _Model:
    """A direction's model as turn_order reads it: its stick axis and the arm's joint delta."""

    def __init__(self, yaw_deg: float) -> None:
        self._R = rot_z(np.radians(yaw_deg)) @ rot_y(np.pi / 2)

    def exploring_rotation(self) -> np.ndarray:
        return self._R.copy()

    def joint_delta(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.asarray(model().joint_delta(a, b))


class _Reach:
    def __init__(self, q_by_cell: dict[Index, np.ndarray], g: GridSpec = G) -> None:
        self.grid = g
        self._q = q_by_cell

    def is_in_reach(self, i: Index) -> bool:
        return i in self._q

    def q_of(self, i: Index) -> np.ndarray | None:
        q = self._q.get(i)
        return None if q is None else q.copy()


def _q(j1_deg: float) -> np.ndarray:
    return np.radians([j1_deg, 200.0, 70.0, 250.0, 0.0, 0.0])


def _pass(yaw_deg: float, q_by_cell: dict[Index, np.ndarray]) -> object:
    return SimpleNamespace(
        model=_Model(yaw_deg),
        reach=_Reach(q_by_cell),
        table=SimpleNamespace(axis=_Model(yaw_deg).exploring_rotation()[:, 2]),
    )


def test_turn_time_is_the_slowest_joints_and_continuous_joints_go_the_short_way() -> None:
    a, b = _q(10.0), _q(350.0)  # joint 1 is continuous: 20 degrees apart, not 340
    assert turn_s(model(), a, b, SPEED) == pytest.approx(np.radians(20.0) / SPEED[0])
    reach = _Reach({(0, 0, 0): _q(100.0), (1, 0, 0): _q(30.0)})
    assert cheapest_turn(model(), _q(10.0), reach, [(0, 0, 0), (1, 0, 0)], SPEED) == (
        round(np.radians(20.0) / SPEED[0], 3),
        (1, 0, 0),
    )
    assert cheapest_turn(model(), _q(10.0), reach, [(2, 0, 0)], SPEED) is None


def test_the_next_direction_is_the_cheapest_turn_not_the_smallest_axis_angle() -> None:
    """Direction 1 is 20 degrees off the current stick axis but its poses lie half a turn of
    the base away (the other branch of the arm); direction 2 is 40 degrees off on the arm's
    own branch: 2 comes first. By axis angle alone (the order before) 1 came first."""
    cell = (1, 0, 0)
    ps = [
        _pass(0.0, {cell: _q(250.0)}),
        _pass(20.0, {cell: _q(80.0)}),
        _pass(40.0, {cell: _q(235.0)}),
    ]
    rig = SimpleNamespace(arm=SimpleNamespace(limits=SimpleNamespace(speed_rad_s=SPEED)))
    free = frozenset({cell})
    assert turn_order(rig, G, ps, free, 0, _q(250.0)) == [0, 2, 1]  # type: ignore[arg-type]
    # From the other branch, the other way round; the current direction always first.
    assert turn_order(rig, G, ps, free, 0, _q(80.0)) == [0, 1, 2]  # type: ignore[arg-type]
    assert turn_order(rig, G, ps, free, 2, _q(80.0)) == [2, 1, 0]  # type: ignore[arg-type]


def test_the_same_direction_again_goes_on_without_leaving_the_grid(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Two groups in a row at one direction (the first learned something that opened probes
    there again): the second starts where the tip is; the grid is never left (it was left and
    entered again before, a transit out and in)."""
    g = GridSpec.placed((2, 2, 2), 0.06, 0.66, -0.04)
    rig, clock = make_rig(grid_spec=g)
    from test_directions import direction_pass

    p = direction_pass(g, (30.0, 30.0))
    calls: list[int] = []

    def twice(*a, **kw):  # type: ignore[no-untyped-def]
        calls.append(1)
        return 0 if len(calls) <= 2 else None

    monkeypatch.setattr(passes_mod, "next_direction", twice)
    leaves: list[Index | None] = []
    real_leave = Explorer.leave_grid

    async def counted(self, towards=None):  # type: ignore[no-untyped-def]
        leaves.append(self.current)
        return await real_leave(self, towards)

    monkeypatch.setattr(Explorer, "leave_grid", counted)
    cells = ExplorationMap(g)

    async def main() -> None:
        async with rig:
            await passes_mod.explore_passes(
                rig, g, lambda: make_planner("sweep", g, 0), [p], cells, None, None, True,
                rule=probe_rule(profile()),
            )  # fmt: skip

    clock.run(main())
    assert len(calls) >= 3  # two groups at direction 0, then none
    assert leaves == []
    assert cells.unknown_count == 0
    assert len(list(cells.cells(CellState.FREE))) == 8


def test_a_turn_inside_whose_probe_was_refused_is_not_made_again_on_the_same_map(
    monkeypatch,  # type: ignore[no-untyped-def]
) -> None:
    """A launch that is an island at this direction: the tool turns inside the grid to reach
    it, and the probe from there is refused before any motion. The next group at this direction
    with the map unchanged does not turn again (the same turn lands on the same pose, where the
    same line is refused: five turns of 12 s each on the benchmark world); once the map learns
    something, it does. Before, every group turned again."""
    from hapex.runtime import probe_left
    from hapex.runtime.clock import SimClock

    g = GridSpec.placed((3, 1, 2), 0.06, 0.66, -0.04)
    target, launch = (2, 0, 1), (1, 0, 1)
    monkeypatch.setattr(probe_left, "probeable_cells", lambda *a, **k: {target: (0, launch)})
    probes: list[Index] = []

    class _Explorer:
        current: Index | None = (0, 0, 0)

        def passable_path(self, a: Index, b: Index) -> None:
            return None  # an island at this direction

        def passable(self) -> frozenset[Index]:
            return frozenset()  # no entry leads there either

        async def probe_planned(self, t: Index, la: Index, through=frozenset()) -> bool:  # type: ignore[no-untyped-def]
            probes.append(t)
            return False  # refused from the pose the turn left the arm in

    turns: list[Index] = []

    async def turn(la: Index) -> bool:
        turns.append(la)
        return True

    cells = ExplorationMap(g)
    rig = SimpleNamespace(clock=SimClock(), scene=None)
    p = SimpleNamespace(table=None, reach=SimpleNamespace(is_in_reach=lambda i: True))
    memo: dict[tuple[Index, Index], int] = {}

    async def group() -> None:
        await probe_left.probe_what_is_left(
            _Explorer(), rig, g, p, cells, None, {}, turn=turn, refused_turns=memo,  # type: ignore[arg-type]
        )  # fmt: skip

    asyncio.run(group())
    asyncio.run(group())
    assert turns == [launch] and probes == [target]
    cells.classify((0, 0, 0), CellState.FREE)
    asyncio.run(group())
    assert turns == [launch, launch] and probes == [target, target]


def test_a_back_out_opens_the_cells_the_stick_rests_beside(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """A joint move stopped part-way by its step ahead (the obstacle family's clutter seed 2 on
    eb4b097 with a cheapest-turn entry: an inside turn, the stick resting 0.5 mm from the
    occupied (4, 0, 0)) backs out along the poses it came by. The rest pose and every back
    pose checked clear, but the back-out's sixth step, measured to an encoder count and across
    the backlash on the reversal, read as inside that cell: the run stopped ('joint move back
    after a stop did not get back'). Each back leg now opens to the stick the cells it rests
    within 3 mm of, as a line retract opens the cells it is in. (On this main that world takes
    another route: reach's pivot turns.)"""
    from hapex.runtime import joint_touch
    from hapex.runtime.motion import MoveKind, MoveOutcome

    tip = np.zeros(3)
    opened: list[frozenset[Index]] = []
    margins: list[float] = []

    async def move_joints(_ex, _q, retract=False, open_cells=frozenset()):  # type: ignore[no-untyped-def]
        assert retract
        opened.append(open_cells)
        return MoveOutcome(MoveKind.RETRACT, True, tip, tip, tip)

    class _Backing:
        status = SimpleNamespace(phase="")
        rig = SimpleNamespace(executor=None)

        def _reset_latch(self) -> None:
            pass

        def _stick_cells_now(self, margin_m: float = 0.0) -> frozenset[Index]:
            margins.append(margin_m)
            return frozenset({(4, 0, 0)}) if margin_m >= 0.0005 else frozenset()

        def _backed(self, back: MoveOutcome, _what: str) -> None:
            assert back.reached

    monkeypatch.setattr(joint_touch, "move_joints", move_joints)
    out = MoveOutcome(MoveKind.TRANSIT, False, tip, tip, tip)
    out.joint_path = [(_q(250.0 - 3.0 * i), True) for i in range(4)]
    asyncio.run(
        joint_touch.back_along_path(_Backing(), out, _q(250.0), "joint move back after a stop")  # type: ignore[arg-type]
    )
    assert len(opened) >= 2 and all((4, 0, 0) in cells for cells in opened)
    assert margins and min(margins) == joint_touch.BACK_OPEN_MARGIN_M == 0.003


def test_a_reentry_enters_where_its_turn_and_path_are_quickest() -> None:
    """A re-entry at one direction: entry (0, 0, 0) has the shorter path of cells to the launch
    (2 against 4) but its pose lies on the other branch of the arm from where it waits (joint
    1 160 degrees away: ~9 s at the joint moves' half of the limits), (2, 0, 0)'s 15 degrees
    away. By path length alone (the order before) it entered at (0, 0, 0); by time at (2, 0, 0),
    and with both on the arm's own branch by the shorter path again."""
    from hapex.runtime.probe_left import reentry_order

    def explorer(q_by_cell: dict[Index, np.ndarray]) -> object:
        executor = SimpleNamespace(
            measured_q=lambda: _q(250.0),
            arm=SimpleNamespace(limits=SimpleNamespace(speed_rad_s=SPEED)),
        )
        return SimpleNamespace(
            rig=SimpleNamespace(executor=executor, model=model()),
            grid=G,
            transit_speed_mps=0.2,
            reach=_Reach(q_by_cell),
        )

    entries = [(2, (0, 0, 0)), (4, (2, 0, 0))]
    far = explorer({(0, 0, 0): _q(90.0), (2, 0, 0): _q(235.0)})
    assert reentry_order(far, entries) == [(2, 0, 0), (0, 0, 0)]  # type: ignore[arg-type]
    near = explorer({(0, 0, 0): _q(240.0), (2, 0, 0): _q(235.0)})
    assert reentry_order(near, entries) == [(0, 0, 0), (2, 0, 0)]  # type: ignore[arg-type]


def test_an_inside_turn_goes_by_the_direction_its_joint_moves_are_quickest_at() -> None:
    """A launch (1, 0, 1) that is an island at the probe's direction 0; directions 1 and 2 both
    reach it from the near face by the same two cells. Direction 1's poses lie half a turn of
    the base away from direction 0's there (the other branch of the arm), direction 2's on the
    same branch: by the cells alone (the order before) the turn went via 1 (the lower index),
    by the time of its joint moves it goes via 2 (the turn at the cell, 160 against 20 degrees
    of joint 1, and the turn onto the entry's pose from where the arm is)."""
    from hapex.core.passable import TurnTimes, plan_inside_turn
    from hapex.core.probe_options import DirectionTable

    g = GridSpec.placed((3, 1, 2), 0.06, 0.66, -0.04)
    cells = [(w, 0, d) for w in range(3) for d in range(2)]
    launch = (1, 0, 1)
    t0 = DirectionTable(model(), _Reach({launch: _q(250.0)}, g))  # type: ignore[arg-type]
    t1 = DirectionTable(model(), _Reach({c: _q(90.0) for c in cells}, g))  # type: ignore[arg-type]
    t2 = DirectionTable(model(), _Reach({c: _q(230.0) for c in cells}, g))  # type: ignore[arg-type]
    free = frozenset(cells)
    tables = [t0, t1, t2]
    by_cells = plan_inside_turn(g, free, tables, 0, launch, None)
    assert by_cells is not None and by_cells.via == 1
    times = TurnTimes(SPEED * 0.5, 0.3, _q(250.0))
    by_time = plan_inside_turn(g, free, tables, 0, launch, None, times)
    assert by_time is not None and by_time.via == 2
    assert by_time.face_path == ((1, 0, 0), launch) and by_time.turn_at == launch
