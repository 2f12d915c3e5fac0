"""Retracts run with the contact thresholds off (the stick still presses on what it touched),
but not blind: a force above the profile's retract limit, or growing by a threshold beyond the
force the retract began with, is a snag and stops the retract at once."""

from __future__ import annotations

import numpy as np
from simrig import make_rig, mock_of, model, run_on, solve, true_q, true_tip

from drivers.kinova.pacer import ZERO
from drivers.optoforce.sensor import ForceSample
from drivers.optoforce.status import Fault, encode_status
from hapex.config import ContactConfig
from hapex.core.control import StopReason
from hapex.core.world import Box, World
from hapex.runtime.contact import ContactMonitor, MonitorMode
from hapex.runtime.motion import MoveKind
from hapex.runtime.stop import StopLatch
from hapex.sim.contact import dome_force

START = np.array([0.63, 0.0, 0.10])
WALL_X = 0.66


def test_a_snag_during_the_retract_stops_it() -> None:
    """The stick catches on what it touched (a spring pulling the tip back towards the contact
    point): the retract stops within a few millimetres instead of dragging it 3 cm."""
    world = World("wall", (Box((WALL_X, -1.0, -1.0), (WALL_X + 0.3, 1.0, 2.0), "wall"),))
    rig, clock = make_rig(world, None, solve(START))
    assert rig.sim is not None
    sensor = rig.sim.sensor
    wall_source = sensor.force_source
    peak: list[float] = [0.0]
    seen: dict[str, object] = {}

    def snagged(snag_m: np.ndarray, k_n_per_m: float = 2000.0):  # type: ignore[no-untyped-def]
        # The simulated DAQ filters the whole source (drivers.optoforce.sim), snag included.
        def source(t_s: float) -> tuple[float, float, float]:
            q = true_q(rig)
            pull = -k_n_per_m * (model().fk_tip(q)[:3, 3] - snag_m)
            f = np.asarray(wall_source(t_s)) + dome_force(model().fk_sensor(q)[:3, :3], pull)
            peak[0] = max(peak[0], float(np.linalg.norm(f)))
            return (float(f[0]), float(f[1]), float(f[2]))

        return source

    async def body() -> None:
        probe = await rig.executor.move_line(
            START + np.array([0.08, 0.0, 0.0]), 0.1, MoveKind.PROBE
        )
        assert probe.reason is StopReason.CONTACT
        rig.latch.reset()
        snag = true_tip(rig)
        sensor.force_source = snagged(snag)
        peak[0] = 0.0
        out = await rig.executor.move_line(START, 0.2, MoveKind.RETRACT)
        seen["out"] = out
        seen["drag_m"] = float(np.linalg.norm(true_tip(rig) - snag))

    run_on(rig, clock, body)
    out = seen["out"]
    assert out.reason is StopReason.RETRACT_FORCE and not out.reached  # type: ignore[attr-defined]
    assert "force during retract" in out.stop.detail  # type: ignore[attr-defined]
    # Before: the retract "reached" its end, dragging the snag 29 mm at up to 59 N.
    assert seen["drag_m"] < 0.015, seen["drag_m"]
    assert mock_of(rig).velocities_rad_s == ZERO
    assert peak[0] < 30.0, peak[0]


def test_the_retract_limit_starts_from_the_force_the_retract_began_with() -> None:
    cfg = ContactConfig()
    latch = StopLatch()
    mon = ContactMonitor(cfg, latch)
    mon.last_force_n = (0.0, 9.0, 12.0)  # pressing harder than the retract limit already
    mon.arm_for_move(retract=True)
    assert mon.mode is MonitorMode.CEILING
    assert mon.ceiling_n == 15.0 + cfg.lateral_threshold_n
    mon.last_force_n = (0.0, 1.0, 0.5)
    mon.arm_for_move(retract=True)
    assert mon.ceiling_n == cfg.retract_limit_n
    mon.arm_for_move(retract=False)
    assert mon.mode is MonitorMode.CONTACT and mon.armed


def _side_hit_then_back(post_x_m: float):  # type: ignore[no-untyped-def]
    """A post beside the stick near its tip, met at transit speed by a sideways move: the
    stop presses the stick past the sensor's lateral range (the simulated OMD-20-SE-40N flags
    overload over 20 N). Returns (peak lateral N, the retract's outcome)."""
    world = World("post", (Box((post_x_m, 0.06, -1.0), (post_x_m + 0.03, 0.16, 2.0), "post"),))
    rig, clock = make_rig(world, None, solve(START))
    seen: dict[str, object] = {}

    async def body() -> None:
        side = START + np.array([0.0, 0.12, 0.0])
        hit = await rig.executor.move_line(side, 0.2, MoveKind.TRANSIT)
        assert hit.reason is StopReason.CONTACT
        seen["peak"] = rig.monitor.peaks_n[-1][0]
        rig.latch.reset()
        seen["back"] = await rig.executor.move_line(START, 0.2, MoveKind.RETRACT)
        seen["tip"] = true_tip(rig)
        seen["unload"] = rig.monitor.overload_unload_samples

    run_on(rig, clock, body)
    return seen


def test_a_retract_begun_over_the_sensors_range_backs_out() -> None:
    """Before: the first overloaded sample of the retract tripped RETRACT_FORCE, leaving the
    stick pressed on the post at ~27 N (an explore on the table world at 5x5x4 ended exit 4 on
    a sliver touched in transit)."""
    seen = _side_hit_then_back(0.62)
    assert seen["peak"] > 20.0, seen["peak"]  # the sensor's lateral range was exceeded
    out = seen["back"]
    assert out.reached and out.reason is None, out.stop  # type: ignore[attr-defined]
    assert seen["unload"] > 0  # the overloaded samples were seen and tolerated
    assert np.linalg.norm(seen["tip"] - START) < 0.002  # type: ignore[operator]


def _overloaded(t_s: float, fy_n: float) -> ForceSample:
    return ForceSample(t_s, 0, encode_status(Fault.OVERLOAD_FY), 0.0, fy_n, 0.0)


def test_an_overload_is_tolerated_only_while_the_contact_unloads() -> None:
    cfg = ContactConfig()
    latch = StopLatch()
    tip = [np.array([0.70, 0.10, 0.0])]
    mon = ContactMonitor(cfg, latch, tip_position=lambda: tuple(tip[0]))
    assert mon.on_sample(ForceSample(0.0, 0, 0, 0.0, 2.5, 0.0)) is not None  # detected here
    latch.reset()
    tip[0] = np.array([0.70, 0.112, 0.0])  # 12 mm of travel to rest, pressing past the range
    mon.on_sample(_overloaded(0.01, 20.0))
    mon.arm_for_move(retract=True)
    tip[0] = np.array([0.70, 0.10, 0.0])  # backed out 12 mm: still within 12 + 5 mm
    mon.on_sample(_overloaded(0.02, 20.0))
    assert not latch.tripped
    tip[0] = np.array([0.70, 0.094, 0.0])  # 18 mm: the contact should have unloaded
    mon.on_sample(_overloaded(0.03, 20.0))
    assert latch.tripped and latch.event is not None
    assert latch.event.reason is StopReason.RETRACT_FORCE
    assert "beyond the sensor's range" in latch.event.detail


def test_without_a_tip_position_an_overloaded_retract_stops() -> None:
    latch = StopLatch()
    mon = ContactMonitor(ContactConfig(), latch)
    mon.on_sample(_overloaded(0.0, 20.0))
    latch.reset()
    mon.arm_for_move(retract=True)
    mon.on_sample(_overloaded(0.01, 20.0))
    assert latch.tripped
