"""The simulated rig's fast paths give the same numbers as the plain computation, bit for bit:
the clear-of-boxes cache of the force source, the simulated DAQ's blocks of vibration and noise
(with faults injected in the middle), the callback stream, and SimClock.call_at's order."""

from __future__ import annotations

import asyncio

import numpy as np

from drivers.optoforce.sim import SimulatedSensor
from hapex.config import load_profile
from hapex.core.world import Box, World
from hapex.runtime.clock import SimClock
from hapex.runtime.sim_force import PoseTrack, make_force_source
from hapex.sim.contact import dome_force, stick_contact, weight_base_n

WORLD = World(
    "two",
    (
        Box((0.70, -0.10, -0.20), (0.80, 0.10, 0.05), "post"),
        Box((0.50, 0.30, -0.20), (0.60, 0.40, 0.00), "far"),
    ),
)


class ScriptedTrack(PoseTrack):
    """A PoseTrack whose poses come from a script (the stick sweeps down into the post)."""

    def __init__(self) -> None:
        self.period_s = 0.01
        self._cycles = []
        self.version = 0
        self.n = 0

    def _pose(self):  # type: ignore[override]
        z = 0.25 - 0.004 * self.n  # 4 mm per cycle: the tip enters the post's top after 50
        tip = np.array([0.75, 0.0, z])
        sensor = tip + np.array([-0.25, 0.05, 0.15])
        ang = 0.01 * self.n
        R = np.array(
            [[np.cos(ang), -np.sin(ang), 0.0], [np.sin(ang), np.cos(ang), 0.0], [0.0, 0.0, 1.0]]
        )
        return sensor, tip, R


def _source(track: object) -> tuple:
    """The sim profile's force source over ``track``, its touches, the stick's weight, the
    contact stiffness and the stick radius."""
    profile = load_profile("sim")
    touches: list[tuple[float, float]] = []
    source = make_force_source(profile, None, None, WORLD, track, touches)  # type: ignore[arg-type]
    weight = weight_base_n(profile.tool.stick_mass_kg)
    return (
        profile,
        source,
        touches,
        weight,
        profile.sensor.contact_stiffness_n_per_m,
        profile.tool.stick_radius_m,
    )


def test_force_source_with_the_clearance_cache_is_the_plain_contact_model_bit_for_bit():
    track = ScriptedTrack()
    profile, source, touches, weight, k, r = _source(track)
    clear = touching = 0
    for cycle in range(80):
        t_k = 0.005 + 0.01 * cycle
        track.n = cycle
        track.on_cycle(t_k)
        for j in range(10):  # the 1 kHz element samples until the next cycle, 1 ms late
            t = t_k + 0.001 * j - 0.001
            p_s, tip, R = track.at(t)
            c = stick_contact(WORLD, p_s, tip, r, k)
            f = dome_force(R, c.force_base_n + weight)
            want = (float(f[0]), float(f[1]), float(f[2]))
            assert source(t) == want
            clear += c.depth_m == 0.0
            touching += c.depth_m > 0.0
    assert clear > 300 and touching > 100  # both paths were taken
    assert touches and touches[0][1] > 0.0


class PlainSensor(SimulatedSensor):
    """The per-sample computation, without the blocks."""

    def _measured_fast(self, k, t_elem):  # type: ignore[override]
        return self.measured_n(t_elem)


def _force(t: float) -> tuple[float, float, float]:
    return (0.3 * np.sin(7 * t), 1.5 + 0.2 * t, -2.0 + (3.0 if 0.4 < t < 0.6 else 0.0))


def _stream(cls: type[SimulatedSensor], push: bool, rate_hz: float) -> list[tuple]:
    clock = SimClock()
    sensor = cls(_force, clock, rate_hz=rate_hz, seed=7, filter_hz=150.0, latency_s=0.001)
    got: list[tuple] = []

    def keep(s) -> None:  # type: ignore[no-untyped-def]
        got.append((s.t_s, s.counter, s.status, s.fx_n, s.fy_n, s.fz_n))

    async def faults() -> None:
        await clock.sleep_until(0.2503)
        sensor.drop_frames(0.3)
        await clock.sleep_until(0.3007)
        sensor.clear_fault()
        await clock.sleep_until(0.5)
        sensor.corrupt_bytes(0.2)
        await clock.sleep_until(0.55)
        sensor.clear_fault()

    async def main() -> None:
        async with sensor:
            f = asyncio.ensure_future(faults())
            if push:
                ended: list[BaseException | None] = []
                cancel = sensor.push_to(keep, ended.append)
                assert cancel is not None
                await clock.sleep_until(1.0005)
                cancel()
                assert ended == []
            else:
                async for s in sensor.samples():
                    keep(s)
                    if clock.now_s() >= 1.0:
                        break
            await f

    clock.run(main())
    return got


def test_the_daq_blocks_and_the_callback_stream_give_the_per_sample_stream_bit_for_bit():
    for rate_hz in (1000.0, 250.0):
        plain = _stream(PlainSensor, push=False, rate_hz=rate_hz)
        assert len(plain) > 0.6 * rate_hz  # the faults lost some
        assert _stream(SimulatedSensor, push=False, rate_hz=rate_hz) == plain
        pushed = _stream(SimulatedSensor, push=True, rate_hz=rate_hz)
        assert len(pushed) >= len(plain) - 1  # the iterator keeps the one that ends it
        assert pushed == plain[: len(pushed)]


def test_call_at_runs_where_a_task_sleeping_until_the_same_instant_would():
    clock = SimClock()
    order: list[str] = []

    async def sleeper(name: str, t: float) -> None:
        await clock.sleep_until(t)
        order.append(name)

    async def main() -> None:
        tasks = [asyncio.ensure_future(sleeper("a", 0.5))]
        await asyncio.sleep(0)
        clock.call_at(0.5, lambda: order.append("cb"))
        clock.call_at(0.25, lambda: order.append("early"))
        tasks.append(asyncio.ensure_future(sleeper("b", 0.5)))
        await asyncio.gather(*tasks)
        clock.call_at(0.0, lambda: order.append("now"))  # due already: like sleep(0)
        await asyncio.sleep(0)

    clock.run(main())
    assert order == ["early", "a", "cb", "b", "now"]


class TaskClock(SimClock):
    """The simulated clock without call_at: the rig runs its sensor, pacer and firmware as
    tasks (the plain way)."""

    call_at = None  # type: ignore[assignment]


def _probe_and_retract(clock: SimClock) -> tuple[list, list, list]:
    from simrig import profile, solve

    from hapex.runtime.motion import MoveKind
    from hapex.runtime.rig import build_sim_rig

    start = np.array([0.63, 0.0, 0.10])
    world = World("wall", (Box((0.66, -1.0, -1.0), (0.96, 1.0, 2.0), "wall"),))
    rig = build_sim_rig(profile(), world, clock, q0_rad=solve(start))

    async def main() -> None:
        async with rig:
            out = await rig.executor.move_line(
                start + np.array([0.08, 0.0, 0.0]), 0.1, MoveKind.PROBE
            )
            assert out.reason is not None and out.reason.value == "contact"
            rig.latch.reset()
            await rig.executor.move_line(start, 0.2, MoveKind.RETRACT)

    clock.run(main())
    samples = [(s.t_s, s.counter, s.fx_n, s.fy_n, s.fz_n) for s in rig.samples]
    events = [(e.t_s, e.counter, e.lateral_n, e.axial_n) for e in rig.monitor.events]
    traj = [(p.t_s, tuple(p.q_rad)) for p in rig.executor.trajectory]
    return samples, events, traj


def test_the_rig_on_clock_callbacks_moves_and_touches_exactly_as_with_tasks():
    with_tasks = _probe_and_retract(TaskClock())
    assert len(with_tasks[1]) == 1 and len(with_tasks[0]) > 500
    assert _probe_and_retract(SimClock()) == with_tasks


def _line_after_a_stall(stall_s: float) -> tuple[float, float]:
    """On the real clock: a transit right after the loop was held up ``stall_s`` with the
    arm at rest (as a computation between passes holds it): the largest step-to-step change
    of the joints' velocity (rad per step) and the largest tip-reference distance (m)."""
    import time

    from simrig import model, profile, solve

    from hapex.runtime.clock import RealClock
    from hapex.runtime.motion import MoveKind
    from hapex.runtime.rig import build_sim_rig

    clock = RealClock()
    start = solve(np.array([0.70, 0.0, 0.10]))
    rig = build_sim_rig(profile(), World("empty", ()), clock, q0_rad=start, model=model())

    async def main() -> None:
        async with rig:
            time.sleep(stall_s)  # the loop held up: every cycle of the base is overdue
            out = await rig.executor.move_line(np.array([0.70, 0.10, 0.10]), 0.1, MoveKind.TRANSIT)
            assert out.reached

    clock.run(main())
    q = np.array([p.q_rad for p in rig.executor.trajectory])
    d2 = float(np.abs(q[2:] - 2 * q[1:-1] + q[:-2]).max())
    err = max(float(np.linalg.norm(np.subtract(p.tip_m, p.ref_m))) for p in rig.executor.trajectory)
    return d2, err


def test_after_the_loop_was_held_up_the_base_catches_up_before_the_next_control_step():
    """Real clock (about 4 s). The simulated base's cycles missed while the loop was held up
    run at once, in time order, before the next control step: the move runs as after no
    stall (0.0010 rad per step, 0.8 mm). Run one by one between the control steps, as two
    catching-up tasks did, they made the joints swing (0.025 rad per step, 5.5 mm off the
    reference after a 2 s stall) and a 10x10x6 real-clock run stop on a 14 mm tracking error
    right after its first pass."""
    d2, err = _line_after_a_stall(1.5)
    assert d2 < 0.008 and err < 0.003, (d2, err)


class BytesSensor(SimulatedSensor):
    """Every frame as bytes through the decoder (no bytes-free path)."""

    def __init__(self, *a, **k) -> None:  # type: ignore[no-untyped-def]
        super().__init__(*a, **k)
        self.decoder.feed_data = lambda *args: None  # type: ignore[method-assign]


def _saturating(t: float) -> tuple[float, float, float]:
    """Beyond the range now and then: overload flags, and counts saturated in the frame."""
    spike = 120.0 if 0.3 < t < 0.35 else 0.0
    return (0.3 * np.sin(7 * t) - spike, 1.5 + spike, -2.0 + 2 * spike)


def test_the_frames_without_bytes_are_the_decoded_bytes_sample_for_sample():
    def run(cls: type[SimulatedSensor]) -> tuple[list[tuple], dict]:
        clock = SimClock()
        sensor = cls(
            _saturating, clock, rate_hz=1000.0, seed=3, filter_hz=150.0, stale_after_periods=50
        )
        got: list[tuple] = []

        async def main() -> None:
            async with sensor:
                n = 0
                async for s in sensor.samples():
                    got.append((s.t_s, s.counter, s.status, s.fx_n, s.fy_n, s.fz_n, s.raw_counts))
                    n += 1
                    if n == 150:
                        sensor.corrupt_bytes(0.3)  # partial frames held back in the decoder
                    if n == 200:
                        sensor.clear_fault()
                    if clock.now_s() >= 0.6:
                        break

        clock.run(main())
        st = sensor.decoder.stats
        stats = {k: getattr(st, k) for k in ("bytes_in", "frames_accepted", "data_frames")}
        stats.update(gaps=st.gaps, missing=st.frames_missing, pending=sensor.decoder.pending_bytes)
        return got, stats

    fast, fast_stats = run(SimulatedSensor)
    slow, slow_stats = run(BytesSensor)
    assert fast == slow and fast_stats == slow_stats
    assert any(s[2] != 0 for s in fast)  # overloads were flagged
    assert any(abs(c) == 32767 or c == -32768 for s in fast for c in s[6])  # and saturated


def test_the_monitor_without_hypot_below_the_threshold_judges_as_classify_force():
    """Forces within a few ulps of the lateral threshold, of the axial threshold and of the
    retract limit: the same verdicts, events and peaks as the plain classification."""
    import math

    from drivers.optoforce.sensor import ForceSample
    from hapex.config import ContactConfig
    from hapex.runtime.contact import ContactMonitor, classify_force
    from hapex.runtime.stop import StopLatch

    cfg = ContactConfig()
    lt, at = cfg.lateral_threshold_n, cfg.axial_threshold_n
    rng = np.random.default_rng(5)
    forces = []
    for _ in range(4000):
        ang = rng.uniform(0, 2 * math.pi)
        m = lt * (1 + rng.choice([-1, 1]) * rng.choice([0, 1e-16, 3e-16, 1e-12, 1e-9, 1e-3]))
        fz = rng.choice([at, math.nextafter(at, 0), math.nextafter(at, 9), 0.1, -at])
        forces.append((m * math.cos(ang), m * math.sin(ang), float(fz)))
    for retract in (False, True):
        mon = ContactMonitor(cfg, StopLatch())
        for i, f in enumerate(forces):
            latch = mon.latch = StopLatch()
            mon.arm_for_move(retract)
            if retract:
                mon.ceiling_n = float(np.linalg.norm(f)) * (1 + rng.choice([-1e-16, 0, 1e-16]))
            event = mon.on_sample(ForceSample(0.001 * i, i, 0, *f))
            over, lateral, axial = classify_force(f, cfg)
            assert mon.over_threshold == over
            if retract:
                tripped = latch.event is not None
                assert tripped == (float(np.linalg.norm(f)) > mon.ceiling_n)
            else:
                assert (event is not None) == over
                if event is not None:
                    assert (event.lateral_n, event.axial_n) == (lateral, axial)
                    assert mon.peaks_n[-1] == (lateral, axial)


def test_the_clearance_bound_takes_the_contact_model_signed_distances_bit_for_bit():
    from hapex.runtime.sim_box_force import _signed_distance_only
    from hapex.sim.contact import _signed_distance

    rng = np.random.default_rng(3)
    for _ in range(50):
        lo = rng.uniform(-0.5, 0.5, 3)
        hi = lo + rng.uniform(0.0, 0.4, 3)
        pts = rng.uniform(-1.0, 1.0, (65, 3))
        plain = _signed_distance(pts, lo, hi)[0]
        assert _signed_distance_only(pts, lo, hi).tobytes() == plain.tobytes()


def test_the_contact_force_per_box_is_the_contact_model_bit_for_bit():
    """box_contact_force against hapex.sim.contact.box_contact: sticks near, across and deep
    inside random boxes (the deepest point outside, and inside where the normal is the
    nearest face's axis), axis-aligned ones among them (equal depths along the stick)."""
    from hapex.runtime.sim_box_force import BoxShape, box_contact_force
    from hapex.sim.contact import box_contact

    rng = np.random.default_rng(5)
    seen = {"none": 0, "outside": 0, "inside": 0}
    for trial in range(1500):
        lo = rng.uniform(-0.3, 0.3, 3)
        box = Box(tuple(lo), tuple(lo + rng.uniform(0.01, 0.3, 3)), "b")
        a = rng.uniform(lo - 0.05, np.asarray(box.max_m) + 0.05)
        b = a + rng.normal(0.0, 0.2, 3)
        if trial % 4 == 0:  # along an axis
            b = a.copy()
            b[trial % 3] += 0.3
        r = float(rng.uniform(0.001, 0.05))
        want = box_contact(box, a, b, r, 2000.0)
        got = box_contact_force(BoxShape(box), a, b, r, 2000.0)
        if want is None:
            assert got is None
            seen["none"] += 1
            continue
        assert got is not None
        assert np.array(got[0]).tobytes() == want.force_base_n.tobytes()
        assert got[1] == want.depth_m
        inside = all(box.min_m[i] <= want.point_m[i] <= box.max_m[i] for i in range(3))
        seen["inside" if inside else "outside"] += 1
    assert min(seen.values()) > 100, seen


class SlowTrack(ScriptedTrack):
    """The stick creeps down onto the post at 0.3 mm per cycle, presses 1 mm, lifts off and
    goes on sideways past the far box's edge (the bounds carried from earlier distances)."""

    def _pose(self):  # type: ignore[override]
        n = self.n
        z = 0.062 - 0.0003 * min(n, 60) + 0.0005 * max(0, n - 60)  # down 18 mm, then up
        y = 0.002 * max(0, n - 90)  # then sideways
        tip = np.array([0.75, y, z])
        sensor = tip + np.array([-0.25, 0.05, 0.15])
        R = np.eye(3) if n % 7 else np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
        return sensor, tip, R


def test_force_source_with_the_distance_bounds_is_the_plain_contact_model_bit_for_bit():
    """A slow approach, a press and a lift-off: every sample of the force source (the boxes
    that may touch, the per-interval and per-sample bounds from earlier distances) is the plain
    contact model's, and the touches the same."""
    track = SlowTrack()
    profile, source, touches, weight, k, r = _source(track)
    clear = touching = 0
    starts = []
    was = 0.0
    for cycle in range(160):
        t_k = 0.005 + 0.01 * cycle
        track.n = cycle
        track.on_cycle(t_k)
        for j in range(10):
            t = t_k + 0.001 * j - 0.001
            p_s, tip, R = track.at(t)
            c = stick_contact(WORLD, p_s, tip, r, k)
            f = dome_force(R, c.force_base_n + weight)
            assert source(t) == (float(f[0]), float(f[1]), float(f[2]))
            if c.depth_m > 0.0 and was <= 0.0:
                starts.append(t)
            was = c.depth_m
            clear += c.depth_m == 0.0
            touching += c.depth_m > 0.0
    assert clear > 800 and touching > 300
    assert [s for s, _ in touches] == starts


def test_the_tool_load_torque_in_floats_is_the_matrix_products():
    """The torque of the tool's weight (plain floats, the fused product the matrix kernel
    uses) against Jc^T m g by numpy's products, on random configurations."""
    from hapex.core.kinematics import ArmModel
    from hapex.core.tool_load import GRAVITY_MPS2, HANDLE_AND_SENSOR_KG, tool_load_torque

    profile = load_profile("sim")
    model = ArmModel.from_profile(profile)
    torque = tool_load_torque(profile, model)
    loads = ((HANDLE_AND_SENSOR_KG, 0.0), (profile.tool.stick_mass_kg, 0.5))
    rng = np.random.default_rng(11)
    exact = 0
    for _ in range(400):
        q = np.asarray(profile.home_rad) + rng.normal(0.0, 1.0, 6)
        J = model.tip_jacobian(q)
        tip, sensor = model.tip_and_sensor_m(q)
        want = np.zeros(6)
        for mass, along in loads:
            x, y, z = (sensor + along * (tip - sensor) - tip).tolist()
            skew = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
            want += (J[:3] - skew @ J[3:]).T @ np.array([0.0, 0.0, -mass * GRAVITY_MPS2])
        got = np.asarray(torque(tuple(q.tolist())))
        assert np.max(np.abs(got - want)) <= 1e-15  # rounding only (a kernel without fma)
        exact += got.tobytes() == want.tobytes()
    assert exact > 0
