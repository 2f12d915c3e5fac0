"""What ``hapex explore`` and ``hapex probe`` runs share: the rig they build, the files they
write after the arm has stopped, and the ground-truth audit of the simulated arm."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hapex import map_export, mapio
from hapex.config import ArmDriver, Profile
from hapex.core.grid import GridSpec
from hapex.core.kinematics import ArmModel
from hapex.core.map import ExplorationMap
from hapex.core.world import World
from hapex.errors import UserError
from hapex.runtime.clock import Clock, RealClock, SimClock
from hapex.runtime.contact_figures import CONTACTS_FILE, write_contacts
from hapex.runtime.rig import Rig, build_sim_rig
from hapex.runtime.runlog import RunFolder
from hapex.runtime.safety import confirm_motion
from hapex.runtime.terrain_files import write_run_terrain

if TYPE_CHECKING:
    from hapex.runtime.prober import ContactPoint


def check_fast(profile: Profile, fast: bool) -> None:
    if profile.drivers.arm is not ArmDriver.MOCK and fast:
        raise UserError("--fast runs on simulated time and needs the simulated arm (mock)")


def build_run_rig(
    profile: Profile,
    world: World,
    grid: GridSpec,
    model: ArmModel,
    fast: bool,
    seed: int,
    what: str,
    yes: bool,
) -> tuple[Clock, Rig]:
    """The real rig (after the operator confirms ``what``) or the simulated one (on simulated
    time with ``fast``)."""
    if profile.drivers.arm is not ArmDriver.MOCK:
        from hapex.runtime.hardware import build_hardware_rig

        confirm_motion(profile, what, yes, False)
        clock: Clock = RealClock()
        return clock, build_hardware_rig(profile, clock, grid, model)
    clock = SimClock() if fast else RealClock()
    return clock, build_sim_rig(profile, world, clock, grid=grid, seed=seed, model=model)


def save_run(
    out: Path, cells: ExplorationMap, run: RunFolder, rig: Rig, contact_records: Sequence[Any]
) -> None:
    """The map, the contacts, the forces and the trajectory (written whatever way the run
    ended)."""
    mapio.save_map(cells, out / mapio.MAP_FILE)
    write_contacts(out / CONTACTS_FILE, contact_records)
    run.write_forces(rig.samples)
    run.write_trajectory(rig.executor.trajectory)


def export_run(
    out: Path,
    cells: ExplorationMap,
    tips_m: Iterable[tuple[float, float, float]],
    contact_points: list[ContactPoint],
    stick_radius_m: float,
) -> dict[str, Any]:
    """The OctoMap and PLY exports and the terrain; returns the terrain's summary."""
    map_export.export_octomap(cells, out / "map.bt")
    map_export.export_ply(cells, out / "map.ply", contacts=list(tips_m))
    return write_run_terrain(out, cells, contact_points, stick_radius_m)


def audit_arm(rig: Rig, model: ArmModel, world: World, run: RunFolder) -> dict[str, Any]:
    """Ground truth (simulated rig only): how often an arm link or the tool touched a world
    box (the stick may)."""
    if rig.sim is None:
        return {}
    from hapex.sim.audit import arm_world_contacts

    hits = arm_world_contacts(model, (p.q_rad for p in rig.executor.trajectory), world)
    if hits:
        run.log(f"ARM TOUCHED THE WORLD (ground truth): {hits[:5]}")
    return {"arm_world_contacts": len(hits)}
