"""Building the rig a command runs on, from a profile and the command-line overrides."""

from __future__ import annotations

from collections.abc import AsyncIterator, Iterator
from contextlib import asynccontextmanager, contextmanager
from dataclasses import replace

import numpy as np

from hapex.config import ArmDriver, Profile
from hapex.core.kinematics import ArmModel
from hapex.core.world import load_world
from hapex.errors import UserError
from hapex.runtime.clock import Clock, RealClock, SimClock
from hapex.runtime.rig import Rig, build_sim_rig
from hapex.runtime.safety import confirm_motion


def with_arm_override(profile: Profile, arm: str) -> Profile:
    if not arm:
        return profile
    try:
        drv = ArmDriver(arm)
    except ValueError:
        names = ", ".join(d.value for d in ArmDriver)
        raise UserError(f"unknown arm driver {arm!r} (available: {names})") from None
    return replace(profile, drivers=replace(profile.drivers, arm=drv))


def ready_configuration(model: ArmModel, profile: Profile) -> np.ndarray:
    """The simulated arm's start: the stick in front of the middle of the grid's first layer,
    at the exploring orientation, on the branch of the profile's ready pose."""
    g = profile.grid.spec()
    x0, y0, z0 = g.origin_m
    w, h, _ = g.shape
    s = g.cell_size_m
    p = np.array([x0 - s / 2, y0 + w * s / 2, z0 + h * s / 2])
    ik = model.ik_tip(p, np.asarray(profile.ready_rad))
    return ik.q if ik.converged else np.asarray(profile.ready_rad)


@contextmanager
def open_rig(
    profile: Profile,
    world: str,
    fast: bool,
    arm: str = "",
    yes: bool = False,
    what: str = "move",
    dry_run: bool = False,
) -> Iterator[tuple[Rig, Clock]]:
    profile = with_arm_override(profile, arm)
    model = ArmModel.from_profile(profile)
    if profile.drivers.arm is not ArmDriver.MOCK:
        if fast:
            raise UserError("--fast runs on simulated time and needs the simulated arm (mock)")
        from hapex.runtime.hardware import build_hardware_rig

        confirm_motion(profile, what, yes, dry_run)
        clock: Clock = RealClock()
        yield build_hardware_rig(profile, clock, None, model, dry_run=dry_run), clock
        return
    clock = SimClock() if fast else RealClock()
    rig = build_sim_rig(
        profile, load_world(world), clock, q0_rad=ready_configuration(model, profile), model=model
    )
    yield rig, clock


@asynccontextmanager
async def running(rig: Rig) -> AsyncIterator[Rig]:
    """``async with rig`` (which stops and releases the arm when starting fails part-way),
    and on real hardware, once the sensor is open, its calibration file looked up by serial."""
    async with rig:
        if rig.sim is None:  # real sensor: say which compensation is in use
            from hapex.runtime.hardware import use_serial_calibration
            from hapex.runtime.safety import say_stderr

            say_stderr(f"hapex: {use_serial_calibration(rig)}")
        yield rig
