"""The motion loop against the faults the simulated hardware can show: a sensor stream gone
stale, a frozen joint, a lost USB link. Each must end the move with its own named reason and
leave the arm at rest (SimClock, ground truth from the mock arm)."""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable

import numpy as np
import pytest
from simrig import EMPTY, make_rig, mock_of, run_on, solve, true_tip

from drivers.errors import DeviceLost
from drivers.kinova.mock import MockFault
from drivers.kinova.pacer import ZERO
from hapex.core.control import StopReason
from hapex.runtime.motion import MoveKind, MoveOutcome
from hapex.runtime.rig import Rig
from hapex.runtime.stop import StopEvent

START = np.array([0.63, -0.06, 0.10])
TARGET = START + np.array([0.0, 0.12, 0.0])


def _move_with_fault_after(
    rig: Rig, delay_s: float, inject: Callable[[], None]
) -> Callable[[], Awaitable[MoveOutcome]]:
    """A probe across the grid with ``inject`` called ``delay_s`` into it."""
    clock = rig.clock

    async def body() -> MoveOutcome:
        async def later() -> None:
            await clock.sleep(delay_s)
            inject()

        task = asyncio.ensure_future(later())
        out = await rig.executor.move_line(TARGET, 0.1, MoveKind.PROBE)
        await task
        return out

    return body


def test_a_stale_sensor_stream_stops_the_move_within_the_stale_time() -> None:
    rig, clock = make_rig(EMPTY, None, solve(START))
    assert rig.sim is not None
    injected: list[float] = []

    def stale() -> None:
        injected.append(clock.now_s())
        rig.sim.sensor.make_stale()  # type: ignore[union-attr]

    out = run_on(rig, clock, _move_with_fault_after(rig, 0.5, stale))
    assert out.reason is StopReason.STALE_SENSOR
    assert not out.reached
    ev = rig.latch.event
    assert ev is not None
    # Tripped no later than the stale time (plus one sample period) after the last sample.
    stale_after = rig.profile.contact.stale_after_s
    assert 0.0 < ev.t_s - injected[0] <= stale_after + 1.0 / rig.profile.sensor.rate_hz + 1e-9
    assert mock_of(rig).velocities_rad_s == ZERO
    # It stopped well short of the target.
    assert float(np.linalg.norm(true_tip(rig) - TARGET)) > 0.03


def test_a_frozen_joint_stops_the_move_on_tracking_error() -> None:
    rig, clock = make_rig(EMPTY, None, solve(START))
    mock = mock_of(rig)
    out = run_on(
        rig,
        clock,
        _move_with_fault_after(rig, 0.4, lambda: mock.inject_fault(MockFault.FROZEN_JOINT)),
    )
    assert out.reason is StopReason.TRACKING_ERROR
    assert out.max_error_m > rig.controller.max_tracking_error_m
    assert mock.velocities_rad_s[1:] == ZERO[1:]
    assert mock.velocities_rad_s[0] == 0.0


def test_a_lost_usb_link_ends_the_move_with_the_driver_error_and_the_base_runs_dry() -> None:
    """The link drops mid-move: the loop's next joint read raises the driver's DeviceLost (the
    CLI turns it into one line, exit 3); the pacer's next point fails too and trips ARM_FAULT;
    the base, receiving no more points, empties its queue and stops by itself."""
    rig, clock = make_rig(EMPTY, None, solve(START))
    mock = mock_of(rig)
    seen: dict[str, object] = {}

    async def body() -> None:
        async def later() -> None:
            await clock.sleep(0.4)
            mock.inject_fault(MockFault.DISCONNECTED)

        task = asyncio.ensure_future(later())
        with pytest.raises(DeviceLost):
            await rig.executor.move_line(TARGET, 0.1, MoveKind.PROBE)
        await task
        await clock.sleep(0.3)
        seen["event"] = rig.latch.event
        seen["queue"] = mock.queue_length
        seen["velocities"] = mock.velocities_rad_s
        seen["tip"] = true_tip(rig)
        mock.clear_fault(MockFault.DISCONNECTED)

    run_on(rig, clock, body)
    ev = seen["event"]
    assert isinstance(ev, StopEvent) and ev.reason is StopReason.ARM_FAULT
    assert isinstance(rig.fault, DeviceLost)
    assert seen["queue"] == 0 and seen["velocities"] == ZERO
    assert float(np.linalg.norm(seen["tip"] - TARGET)) > 0.03  # type: ignore[operator]
