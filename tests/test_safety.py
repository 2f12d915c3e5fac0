"""The safety envelope's parts: the latched emergency stop, the signal guard, the confirmation
before real motion, ``--dry-run`` in the driver, and the dead-man at both levels (the pacer
sends zero when the loop stops feeding it; a late control step stops the move)."""

from __future__ import annotations

import atexit
import os
import signal
import time

import numpy as np
import pytest

from drivers.kinova.dryrun import DryRunArm
from drivers.kinova.mock import ControlState, MockArm
from drivers.kinova.pacer import ZERO
from hapex.config import load_profile
from hapex.core.control import StopReason
from hapex.core.kinematics import ArmModel
from hapex.core.world import load_world
from hapex.errors import UserError
from hapex.runtime import safety
from hapex.runtime.clock import RealClock, SimClock
from hapex.runtime.motion import MoveKind
from hapex.runtime.rig import build_sim_rig
from hapex.runtime.safety import SignalGuard, confirm_motion
from hapex.runtime.session import ready_configuration
from hapex.runtime.stop import StopLatch

# -- the latch ------------------------------------------------------------------------------


def test_emergency_stop_survives_an_ordinary_reset_and_clears_only_explicitly():
    latch = StopLatch()
    latch.trip(StopReason.EMERGENCY_STOP, 1.0, "operator stop")
    latch.reset()
    assert latch.tripped
    assert latch.event is not None and latch.event.reason is StopReason.EMERGENCY_STOP
    latch.reset(emergency=True)
    assert not latch.tripped and latch.event is None


def test_an_ordinary_stop_clears_with_reset_but_the_emergency_under_it_stays():
    latch = StopLatch()
    latch.trip(StopReason.CONTACT, 1.0)
    latch.trip(StopReason.EMERGENCY_STOP, 1.1)
    assert latch.event is not None and latch.event.reason is StopReason.EMERGENCY_STOP
    latch.reset()
    assert latch.tripped and latch.event.reason is StopReason.EMERGENCY_STOP
    latch.reset(emergency=True)
    latch.trip(StopReason.CONTACT, 2.0)
    latch.reset()
    assert not latch.tripped


def test_every_trip_reaches_the_listener_at_once():
    latch = StopLatch()
    seen = []
    latch.on_trip(lambda e: seen.append(e.reason))
    latch.trip(StopReason.WATCHDOG, 0.0)
    latch.trip(StopReason.EMERGENCY_STOP, 0.1)
    assert seen == [StopReason.WATCHDOG, StopReason.EMERGENCY_STOP]


# -- the signal guard ----------------------------------------------------------------------


class Exited(Exception):
    pass


@pytest.fixture()
def no_exit(monkeypatch):
    codes: list[int] = []

    def fake_exit(code: int) -> None:
        codes.append(code)
        raise Exited(code)

    monkeypatch.setattr(safety.os, "_exit", fake_exit)
    return codes


def test_first_signal_latches_a_stop_that_a_retract_reset_cannot_clear():
    # The explorer resets the latch (ordinary reset) before the retract after a contact; a
    # Ctrl-C arriving while the contact stop was latched must still end the run.
    latch = StopLatch()
    said: list[str] = []
    guard = SignalGuard(latch, lambda: 3.0, say=said.append)
    latch.trip(StopReason.CONTACT, 2.9, "lateral 2.5 N")
    guard.handle(signal.SIGINT)
    latch.reset()
    assert guard.interrupted
    assert latch.event is not None
    assert latch.event.reason is StopReason.EMERGENCY_STOP
    assert latch.event.detail == "SIGINT from the operator"
    assert said == [
        "hapex: SIGINT: stopping the arm and saving the run (again after 5 s to quit at once)"
    ]


def test_a_second_signal_within_the_grace_time_is_ignored(no_exit):
    latch = StopLatch()
    said: list[str] = []
    forced: list[bool] = []
    guard = SignalGuard(
        latch, lambda: 0.0, on_force_exit=lambda: forced.append(True), grace_s=60.0, say=said.append
    )
    guard.handle(signal.SIGTERM)
    guard.handle(signal.SIGINT)
    guard.handle(signal.SIGTERM)
    assert guard.count == 3 and guard.signal_name == "SIGTERM"
    assert said[1:] == [
        "hapex: SIGINT ignored: still stopping and saving",
        "hapex: SIGTERM ignored: still stopping and saving",
    ]
    assert not forced and no_exit == []
    assert len(latch.history) == 1  # one stop, not one per signal


def test_a_signal_after_the_grace_time_stops_the_arm_again_and_exits_130(no_exit):
    latch = StopLatch()
    forced: list[bool] = []
    guard = SignalGuard(
        latch,
        lambda: 0.0,
        on_force_exit=lambda: forced.append(True),
        grace_s=0.0,
        say=lambda m: None,
    )
    guard.handle(signal.SIGINT)
    with pytest.raises(Exited):
        guard.handle(signal.SIGINT)
    assert forced == [True] and no_exit == [130]


def test_protect_turns_a_real_sigint_into_the_stop_instead_of_keyboard_interrupt():
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    latch = StopLatch()
    guard = SignalGuard(latch, lambda: 0.0, say=lambda m: None)
    try:
        with guard.protect():
            os.kill(os.getpid(), signal.SIGINT)  # delivered to this (main) thread
            time.sleep(0.01)  # let the handler run between two bytecodes
            assert guard.interrupted and latch.tripped
        # After a signal the guard stays on for the rest of the process.
        assert signal.getsignal(signal.SIGINT) == guard._plain_handler
    finally:
        atexit.unregister(safety._ignore_signals)
        for s, h in before.items():
            signal.signal(s, h)


def test_protect_restores_the_handlers_when_nothing_was_signalled():
    before = signal.getsignal(signal.SIGINT)
    guard = SignalGuard(StopLatch(), lambda: 0.0)
    with guard.protect():
        assert signal.getsignal(signal.SIGINT) == guard._plain_handler
        assert signal.getsignal(signal.SIGTERM) == guard._plain_handler
    assert signal.getsignal(signal.SIGINT) is before


def test_before_the_guard_sigterm_ends_the_command_like_ctrl_c():
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(KeyboardInterrupt), safety.sigterm_as_interrupt():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.05)
    assert signal.getsignal(signal.SIGTERM) is before


def test_the_guard_takes_sigterm_over_and_keeps_it_after_a_signal():
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    guard = SignalGuard(StopLatch(), lambda: 0.0, say=lambda m: None)
    try:
        with safety.sigterm_as_interrupt():
            with guard.protect():
                os.kill(os.getpid(), signal.SIGTERM)  # the stop, not KeyboardInterrupt
                time.sleep(0.01)
            assert guard.interrupted and guard.signal_name == "SIGTERM"
        assert signal.getsignal(signal.SIGTERM) == guard._plain_handler
    finally:
        atexit.unregister(safety._ignore_signals)
        for s, h in before.items():
            signal.signal(s, h)


# -- confirmation before real motion --------------------------------------------------------


def never_ask(prompt: str) -> str:
    raise AssertionError(f"asked: {prompt}")


def test_the_simulated_rig_and_a_dry_run_ask_nothing():
    confirm_motion(
        load_profile("sim"), "explore", yes=False, dry_run=False, ask=never_ask, isatty=False
    )
    confirm_motion(
        load_profile("jaco2-usb"), "explore", yes=False, dry_run=True, ask=never_ask, isatty=False
    )


def test_yes_confirms_in_advance_and_says_what_will_move(capsys):
    confirm_motion(
        load_profile("jaco2-usb"),
        "jog the stick tip",
        yes=True,
        dry_run=False,
        ask=never_ask,
        isatty=False,
    )
    err = capsys.readouterr().err
    assert "About to move the REAL arm (kinova-usb)" in err and "jog the stick tip" in err


def test_no_terminal_and_no_yes_refuses_without_asking():
    with pytest.raises(UserError, match="refusing to move real hardware without a terminal"):
        confirm_motion(
            load_profile("jaco2-usb"),
            "explore",
            yes=False,
            dry_run=False,
            ask=never_ask,
            isatty=False,
        )


@pytest.mark.parametrize("answer", ["yes", "y", " YES ", "Y\n"])
def test_the_prompt_accepts_yes(answer):
    prompts: list[str] = []

    def ask(prompt: str) -> str:
        prompts.append(prompt)
        return answer

    confirm_motion(
        load_profile("jaco2-usb"),
        "explore a 3x3x2 grid",
        yes=False,
        dry_run=False,
        ask=ask,
        isatty=True,
    )
    assert len(prompts) == 1
    assert "REAL arm" in prompts[0] and "explore a 3x3x2 grid" in prompts[0]
    assert prompts[0].endswith("Type 'yes' to continue: ")


@pytest.mark.parametrize("answer", ["", "no", "n", "yess", "ok", "q"])
def test_the_prompt_refuses_anything_else(answer):
    with pytest.raises(UserError, match="not confirmed: nothing moved"):
        confirm_motion(
            load_profile("jaco2-usb"),
            "explore",
            yes=False,
            dry_run=False,
            ask=lambda p: answer,
            isatty=True,
        )


def test_a_closed_terminal_at_the_prompt_is_a_no():
    def ask(prompt: str) -> str:
        raise EOFError

    with pytest.raises(UserError, match="not confirmed"):
        confirm_motion(
            load_profile("jaco2-usb"), "explore", yes=False, dry_run=False, ask=ask, isatty=True
        )


# -- --dry-run in the driver ------------------------------------------------------------------


def test_dry_run_arm_reads_through_and_withholds_everything_that_moves():
    inner = MockArm()
    arm = DryRunArm(inner)
    arm.connect()
    assert inner.state is ControlState.IDLE
    q0 = inner.true_positions_rad
    arm.start()
    arm.send_joint_velocity_point((0.3,) * 6)
    arm.home()
    arm.halt()
    for _ in range(20):
        inner.firmware_cycle()
    assert inner.state is ControlState.IDLE  # control never taken, never homing
    assert inner.queue_length == 0
    assert inner.true_positions_rad == q0
    assert arm.read_joint_positions_rad() == inner.read_joint_positions_rad()
    assert arm.withheld == ["start", "send_joint_velocity_point", "home", "halt"]
    arm.stop()
    arm.close()
    assert inner.state is ControlState.DISCONNECTED
    assert arm.limits is inner.limits


# -- the dead-man, level 1: the pacer -------------------------------------------------------


def sim_rig(clock):
    profile = load_profile("sim")
    model = ArmModel.from_profile(profile)
    return build_sim_rig(
        profile, load_world("empty"), clock, q0_rad=ready_configuration(model, profile), model=model
    )


def test_the_arm_stops_when_the_control_loop_stops_feeding_the_pacer():
    clock = SimClock()
    rig = sim_rig(clock)
    mock = rig.sim.mock
    trace: list[tuple[float, float]] = []
    setpoints: list[float] = []  # the firmware's velocity setpoint of joint 1

    async def scenario() -> None:
        async with rig:
            for _ in range(10):  # the loop feeding a fresh command every 10 ms
                rig.pacer.set_command((0.3, 0.0, 0.0, 0.0, 0.0, 0.0), clock.now_s())
                await clock.sleep(0.01)
            trace.append((clock.now_s(), mock.velocities_rad_s[0]))
            setpoints.append(mock.setpoint_rad_s[0])
            for _ in range(40):  # ... and then it stops (hung, crashed, stuck elsewhere)
                await clock.sleep(0.01)
                trace.append((clock.now_s(), mock.velocities_rad_s[0]))
                setpoints.append(mock.setpoint_rad_s[0])

    stale_before = rig.pacer.stale_count
    clock.run(scenario())
    fed_speed = trace[0][1]
    assert fed_speed > 0.1
    speeds = [v for _, v in trace]
    assert speeds[-1] == 0.0
    assert rig.pacer.stale_count > stale_before
    assert rig.pacer.last_sent == ZERO
    # The firmware's setpoint decays to zero (its deceleration) and never rises again; the
    # joint follows it through its actuator lag: at most two more cycles of speeding up (the
    # lag catching up with the last point fed), then it decays and never speeds up again.
    assert setpoints[-1] == 0.0
    assert all(b <= a + 1e-12 for a, b in zip(setpoints, setpoints[1:], strict=False))
    peak = speeds.index(max(speeds))
    assert peak <= 2
    assert all(b <= a + 1e-12 for a, b in zip(speeds[peak:], speeds[peak + 1 :], strict=False))
    stopped_at = next(t for t, v in trace if v == 0.0)
    assert stopped_at - trace[0][0] < 0.2


# -- the dead-man, level 2: the watchdog on a late control step -------------------------------


def _hanging_jog(
    hangs_s: list[float], then_every_s: float | None = None, **late: float
) -> tuple[object, dict]:
    """A 4 cm jog on the real clock whose sample handler hangs the event loop once for each of
    ``hangs_s`` (after 5 and then every 10 control steps); with ``then_every_s``, after those
    it hangs for the last of them every ``then_every_s`` (a machine that goes on stalling).
    ``late`` sets the lateness rule's figures (quiet_s, hold_timeout_s)."""
    clock = RealClock()
    rig = sim_rig(clock)
    for name, value in late.items():
        setattr(rig.executor.late, name, value)
    result: dict = {"hung": [], "commands": []}
    send = rig.pacer.set_command

    def spy(qd, t_s, **kw):
        result["commands"].append((time.monotonic(), tuple(qd)))
        return send(qd, t_s, **kw)

    rig.pacer.set_command = spy

    async def scenario() -> None:
        async with rig:
            tared = rig.monitor.compensate

            def slow_compensate(sample):
                n = len(rig.executor.step_times_s)
                k = len(result["hung"])
                if k < len(hangs_s) and n >= 5 + 10 * k:
                    result["hung"].append(time.monotonic())
                    time.sleep(hangs_s[k])
                elif (
                    then_every_s is not None
                    and k >= len(hangs_s)
                    and time.monotonic() - result["hung"][-1] >= then_every_s
                ):
                    result["hung"].append(time.monotonic())
                    time.sleep(hangs_s[-1])
                return tared(sample)

            rig.monitor.compensate = slow_compensate
            start = rig.executor.tip_m()
            result["target"] = start + np.array([0.0, 0.0, 0.04])
            result["out"] = await rig.executor.move_line(result["target"], 0.05, MoveKind.JOG)
            result["speeds"] = rig.sim.mock.velocities_rad_s
            result["late_stops"] = rig.executor.late_stops

    clock.run(scenario())
    return rig, result


def test_a_late_control_step_brakes_then_the_move_is_replanned_and_carries_on():
    rig, result = _hanging_jog([0.05])
    out = result["out"]
    assert result["hung"]
    assert result["late_stops"] == 1
    assert out.reached, out.stop
    assert out.final_error_m < 0.002
    late = [e for e in rig.latch.history if e.reason is StopReason.LATE_STEP]
    assert len(late) == 1 and "late" in late[0].detail


def test_repeated_late_steps_hold_the_arm_at_rest_until_the_loop_keeps_time_then_carry_on():
    rig, result = _hanging_jog([0.05, 0.06, 0.07], quiet_s=0.5)
    out = result["out"]
    assert len(result["hung"]) == 3 and result["late_stops"] == 3
    holds = rig.executor.late.holds
    assert len(holds) == 1 and holds[0].quiet and holds[0].held_s >= 0.5
    # The hold began after the third late stop, with the arm braked: nothing moved while it held.
    t_hold = holds[0].t_s
    during = [qd for t, qd in result["commands"] if t_hold < t < t_hold + holds[0].held_s]
    after = [qd for t, qd in result["commands"] if t > t_hold + holds[0].held_s]
    assert during == [] and after  # no command while it held; the move went on after
    assert out.reached, out.stop
    assert out.final_error_m < 0.002
    assert not any(e.reason is StopReason.WATCHDOG for e in rig.latch.history)


def test_lateness_that_goes_on_while_holding_stops_the_move_with_watchdog_and_the_figures():
    rig, result = _hanging_jog(
        [0.05, 0.06, 0.07], then_every_s=0.2, quiet_s=0.5, hold_timeout_s=1.5
    )
    out = result["out"]
    assert len(result["hung"]) > 3  # it went on stalling while the arm held
    assert not out.reached
    assert out.stop is not None and out.stop.reason is StopReason.WATCHDOG
    detail = out.stop.detail
    assert "3 control steps started late" in detail and "limit 30 ms" in detail
    assert "never kept time for 0.5 s" in detail
    holds = rig.executor.late.holds
    assert len(holds) == 1 and not holds[0].quiet and holds[0].held_s >= 1.5
    assert result["speeds"] == ZERO


def test_the_third_hold_within_ten_minutes_stops_the_run():
    from hapex.runtime.motion.late import LateHold, LateSteps, LateVerdict

    late = LateSteps(0.03)
    verdicts = []
    for hold_at in (0.0, 100.0, 200.0):
        verdicts += [late.record(hold_at + dt, 0.08) for dt in (0.0, 1.0, 2.0)]
        if verdicts[-1] is LateVerdict.HOLD:
            late.held(LateHold(hold_at + 2.0, 5.0, 0.0, True))
    B, H, A = LateVerdict.BRAKE, LateVerdict.HOLD, LateVerdict.ABORT
    assert verdicts == [B, B, H, B, B, H, B, B, A]
    assert "after 2 hold(s) at rest within 600 s" in late.abort_reason(202.0)
    # Ten minutes after the first hold, a burst holds again instead.
    assert late.record(700.0, 0.08) is B


# -- a fault ends a jog: no reset makes a rig without its sensor safe ----------------------------


def test_a_stale_sensor_ends_the_jog_and_no_reset_brings_it_back():
    from hapex.runtime.jog_session import Jogger, parse_script

    clock = SimClock()
    rig = sim_rig(clock)
    jogger = Jogger(rig)
    done: list[bool] = []

    async def scenario() -> None:
        async with rig:
            jogger.hold_orientation()
            done.append(await jogger.execute(parse_script("x+")[0]))
            rig.sim.sensor.make_stale()  # the DAQ stops sending
            for cmd in parse_script("x+5 reset x+ x+"):
                done.append(await jogger.execute(cmd))

    clock.run(scenario())
    assert done == [True, False, False, False, False]
    assert jogger.log.moves == 2  # the one that stopped on the stale stream, nothing after
    assert jogger.log.fault is not None and jogger.log.fault.startswith("stale_sensor")
    assert jogger.log.events[-1].endswith("the rig cannot move safely, jog ends")
