"""The rig: arm, sensor, clock, pacer, stop latch, contact monitor, scene and motion executor,
wired together with the background tasks that keep them alive.

Background tasks (all on the one clock):

- the pacer: exactly one velocity point to the arm every 10 ms (the dead-man's first level:
  zero when no fresh command came);
- the simulated base (simulated rig only): one firmware cycle of the mock arm every 10 ms,
  half a cycle after the pacer, like the real base consuming its queue;
- the sensor: every sample goes through the contact monitor the moment it arrives;
- the sensor watchdog: no valid sample within ``contact.stale_after_s`` trips a stale-sensor
  stop.

Any stop trips the latch, whose listener zeroes the pacer and halts the arm synchronously.
The background work is in :mod:`hapex.runtime.rig_tasks`, the simulated rig's set-up in
:mod:`hapex.runtime.sim_rig`.
"""

from __future__ import annotations

import asyncio
import bisect
from collections.abc import Callable
from typing import Any

import numpy as np

from drivers.errors import DriverError
from drivers.kinova.arm import Arm
from drivers.kinova.native_pacer import threaded_pacer
from drivers.kinova.pacer import Pacer, VelocityPacer
from drivers.kinova.pacing import PacingRunner
from drivers.optoforce.sensor import ForceSample, ForceSensor
from hapex.config import Profile
from hapex.core.collision import CollisionScene
from hapex.core.control import ControllerConfig, StopReason
from hapex.core.grid import GridSpec
from hapex.core.kinematics import ArmModel
from hapex.core.tool_load import joint_deflection
from hapex.runtime.clock import Clock
from hapex.runtime.contact import Compensator, ContactMonitor, raw_forces
from hapex.runtime.motion import MotionExecutor
from hapex.runtime.motion.collector import freeze_after_setup, thaw_after_run
from hapex.runtime.motion.identified import apply_identified_arm
from hapex.runtime.retare import TareRecord
from hapex.runtime.rig_tasks import FIRMWARE_PHASE_S, PACER_PHASE_S, RigTasks
from hapex.runtime.sim_rig import SimWorld, build_sim_rig
from hapex.runtime.stop import StopEvent, StopLatch

__all__ = [
    "CONTROLLED_STOPS",
    "FIRMWARE_PHASE_S",
    "PACER_PHASE_S",
    "Rig",
    "SimWorld",
    "build_sim_rig",
]

CONTROLLED_STOPS = frozenset(
    {
        StopReason.COLLISION_PREDICTED,
        StopReason.SINGULARITY,
        StopReason.TRACKING_ERROR,
        StopReason.JOINT_LIMIT,
        # The control loop fell behind: brake from the last point sent (issue 16.8).
        StopReason.LATE_STEP,
        StopReason.WATCHDOG,
    }
)


def _sample_time(sample: ForceSample) -> float:
    return sample.t_s


class Rig(RigTasks):
    """Everything a command that moves the arm needs, and its background tasks."""

    def __init__(
        self,
        profile: Profile,
        model: ArmModel,
        arm: Arm,
        sensor: ForceSensor,
        clock: Clock,
        grid: GridSpec | None = None,
        sim: SimWorld | None = None,
        compensate: Compensator = raw_forces,
        controller: ControllerConfig | None = None,
        threaded_pacing: bool = False,
    ) -> None:
        self.profile = profile
        self.model = model
        self.arm = arm
        self.sensor = sensor
        self.clock = clock
        self.sim = sim
        stale_s = 1.5 * profile.motion.control_period_s
        self.pacer: Pacer = VelocityPacer(arm, stale_after_s=stale_s)
        # Real hardware: a dedicated thread paces the USB calls (each costs milliseconds and
        # must not stall the event loop): the compiled pacer where built (no GIL), else a
        # Python thread; the simulated rig paces on the simulated clock.
        self.pacing_thread: PacingRunner | None = None
        if threaded_pacing:
            from hapex.runtime.realtime import PACING_PRIORITY, wanted

            prio = PACING_PRIORITY if wanted() else None
            self.pacer, self.pacing_thread = threaded_pacer(arm, stale_s, prio)
        self.latch = StopLatch()
        self.latch.on_trip(self._halt)
        self.monitor = ContactMonitor(profile.contact, self.latch, compensate)
        # Without a grid (jog, benchmarks) the scene still holds the robot body.
        lo, hi = model.body_box()
        self.scene: CollisionScene | None = CollisionScene(
            grid, lo, hi, stick_parts=("stick",), body_exempt=model.body_exempt_capsules()
        )
        m = profile.motion
        self.controller = controller or ControllerConfig(
            position_gain_per_s=m.position_gain_per_s,
            orientation_gain_per_s=m.orientation_gain_per_s,
            max_tracking_error_m=m.max_tracking_error_m,
            singular_value_min=m.singular_value_min,
        )
        self.executor = MotionExecutor(
            model,
            arm,
            self.pacer,
            clock,
            self.latch,
            self.monitor,
            self.scene,
            self.controller,
            model.exploring_rotation(),
            period_s=m.control_period_s,
            accel_mps2=m.max_accel_mps2,
            jerk_mps3=m.max_jerk_mps3,
        )
        # The probe speed profile plans with the contact stop this rig makes (see _halt): the
        # budget less half a millimetre for the encoders' resolution at the tip.
        c = profile.contact
        self.executor.stop_budget_m = max(0.5 * c.overtravel_budget_m, c.overtravel_budget_m - 5e-4)
        self.executor.stop_delay_s = c.stop_delay_s
        self.executor.contact_brake_proportional = StopReason.CONTACT in CONTROLLED_STOPS
        # What the profile states as identified of the arm (lag, read-back age, ratio).
        apply_identified_arm(self.executor, m)
        self.executor.deflection = joint_deflection(profile, model)
        self.samples: list[ForceSample] = []
        # The compensated force the contact monitor used for each kept sample (the recording
        # plots it against the thresholds).
        self.compensated_n: list[tuple[float, float, float]] = []
        self.tare_s = 0.3
        self.tare_offset_n: tuple[float, float, float] | None = None
        # The sensor's orientation at the last tare (None: no tare, a calibration compensates).
        self.tare_R_sensor: np.ndarray | None = None
        self.tares: list[TareRecord] = []  # re-tares at new orientations
        self.keep_samples = True
        self.fault: BaseException | None = None
        self._tasks: list[asyncio.Task[Any]] = []
        # Ends the background cycles run as clock callbacks (simulated clock), and what
        # ended one of them (as it would have ended its task).
        self._cancels: list[Callable[[], None]] = []
        self.background_errors: list[BaseException] = []
        self._stopping = False
        self._loop: asyncio.AbstractEventLoop | None = None

    # -- stops ------------------------------------------------------------------------------
    def _halt(self, event: StopEvent) -> None:
        """Latched stop, in the caller's context (no await).

        A contact or a fault stops at once: zero velocity, the queue erased (the firmware then
        decelerates every joint at its limit, the fastest stop there is). A stop the motion
        loop predicted (collision ahead, singularity, tracking error, joint limit) brakes under
        control instead: all joints slow together, so the tool stays on the path whose stopping
        point the loop checked, rather than bending off it."""
        now = self.clock.now_s()
        # Under the pacer's lock: no cycle of the pacing thread can send between the erase and
        # the zero point (or the first point of the brake).
        try:
            with self.pacer.lock:
                if event.reason in CONTROLLED_STOPS:
                    self.arm.erase_queue()
                    self.pacer.brake(now)
                else:
                    self.pacer.stop_now(now)  # drops a brake under way: this stop is harder
                    self.arm.halt()
        except DriverError as e:  # the link is gone: nothing more can be sent
            self.fault = e

    def stop_from_thread(self, reason: StopReason, detail: str) -> StopEvent:
        """A stop asked for by another thread (the jog STOP key): latched at once, so the
        loop's next check sees it; the arm is halted on the event loop's thread, the only one
        that talks to the arm."""
        loop = self._loop
        defer = loop.call_soon_threadsafe if loop is not None and not loop.is_closed() else None
        return self.latch.trip(reason, self.clock.now_s(), detail, defer=defer)

    async def start(self) -> None:
        self._loop = asyncio.get_running_loop()
        # Set-up is done (models, reach tables, scene): it lives for the run, and no collection
        # scans it again. Collected before anything streams: a full collection of a big heap
        # takes longer than the sensor's stale limit.
        freeze_after_setup(not self.clock.simulated)
        self.arm.connect()
        self.arm.start()
        await self.sensor.open()
        pacer_task = False
        if self.pacing_thread is not None:
            self.pacing_thread.start()
            self._tasks.append(asyncio.ensure_future(self._pacing_thread_watch()))
        else:
            period = self.arm.limits.cycle_period_s
            pacer_task = not self._every(PACER_PHASE_S, period, self._pacer_cycle)
        mock = self.sim.mock if self.sim is not None else None
        if mock is not None and self._every(
            FIRMWARE_PHASE_S, mock.limits.cycle_period_s, self._firmware_cycle
        ):
            mock = None
        if pacer_task or mock is not None:
            self._tasks.append(asyncio.ensure_future(self._cycles_task(pacer_task, mock)))
        self._start_sensor_stream()
        # Let the sensor deliver samples at rest before anything moves; without a calibration
        # file, tare on them (valid while the tool keeps its orientation, as exploring does).
        await self.clock.sleep(self.tare_s)
        if self.monitor.compensate is raw_forces:
            self.tare()

    def sensor_rotation(self) -> np.ndarray:
        """R_base_sensor at the measured joints (on the loop's thread)."""
        q = self.executor.measured_q()
        return np.asarray(self.model.fk_sensor(q)[:3, :3], dtype=float)

    def rest_mean_n(self) -> np.ndarray | None:
        """The mean raw reading over the last ``tare_s`` (N, sensor frame), or None."""
        t_end = self.clock.now_s()
        # The samples arrive in time order: the recent ones are a tail of the list.
        start = bisect.bisect_left(self.samples, t_end - self.tare_s, key=_sample_time)
        recent = self.samples[start:]
        if not recent:
            return None
        return np.array(
            [np.mean([getattr(s, a) for s in recent]) for a in ("fx_n", "fy_n", "fz_n")]
        )

    def tare(self) -> tuple[float, float, float]:
        """Offset = mean reading over the last ``tare_s`` (the arm at rest, nothing touching),
        valid at the sensor orientation it was taken at (kept: :mod:`hapex.runtime.retare`
        tares again once the tool has turned)."""
        mean = self.rest_mean_n()
        if mean is None:
            return (0.0, 0.0, 0.0)
        off = (float(mean[0]), float(mean[1]), float(mean[2]))
        self.tare_offset_n = off
        self.tare_R_sensor = self.sensor_rotation()

        def compensate(sample: ForceSample) -> tuple[float, float, float]:
            return (sample.fx_n - off[0], sample.fy_n - off[1], sample.fz_n - off[2])

        self.monitor.compensate = compensate
        return off

    async def stop(self) -> None:
        """Zero velocity, stop streaming, release the arm and the sensor."""
        self._stopping = True
        with self.pacer.lock:
            self.pacer.stop_now(self.clock.now_s())
            try:
                self.arm.halt()
            except DriverError:
                pass
        if self.pacing_thread is not None:
            self.pacing_thread.stop()
        for cancel in self._cancels:
            cancel()
        self._cancels.clear()
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            try:
                await t
            except (asyncio.CancelledError, Exception):
                pass
        self._tasks.clear()
        try:
            self.arm.stop()
        except DriverError:
            pass
        try:
            self.arm.close()
            await self.sensor.close()
        finally:
            thaw_after_run()  # what the moves froze (hapex.runtime.motion.collector)

    async def __aenter__(self) -> Rig:
        try:
            await self.start()
        except BaseException:
            # Control may already be taken: stop and release the arm before the error goes up.
            try:
                await self.stop()
            except Exception:  # noqa: BLE001 - the start failure is the error to report
                pass
            raise
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()
