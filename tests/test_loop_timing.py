"""Real-time plumbing of the control loop: step timing figures, the journal writer thread, the
collector kept out of moves, the scheduling policy."""

from __future__ import annotations

import gc
import os
import threading

import pytest

from hapex import mapio
from hapex.core.grid import CellState, GridSpec
from hapex.core.map import Classification
from hapex.runtime.journal_writer import JournalWriter
from hapex.runtime.motion.collector import paused_while_moving
from hapex.runtime.motion.timing import StepTiming, percentiles
from hapex.runtime.realtime import Scheduling, realtime_thread

GRID = GridSpec((3, 2, 2), 0.1, (0.5, -0.15, 0.1))


def test_percentiles_are_nearest_rank_and_none_without_values():
    assert percentiles([]) == {"p50": None, "p99": None, "max": None}
    values = [i / 1000 for i in range(1, 201)]  # 1..200 ms
    p = percentiles(values)
    assert p["p50"] == pytest.approx(0.100)
    assert p["p99"] == pytest.approx(0.198)
    assert p["max"] == pytest.approx(0.200)


def test_step_timing_keeps_lateness_never_negative_and_compute():
    t = StepTiming()
    assert t.woke(1.0, 0.999) == 0.0  # woke early (a simulated clock): not negative
    assert t.woke(1.02, 1.025) == pytest.approx(0.005)
    t.computed(0.001)
    s = t.summary()
    assert s["loop_lateness_s"]["max"] == pytest.approx(0.005)
    assert s["loop_compute_s"]["p50"] == pytest.approx(0.001)


def test_journal_writer_writes_every_change_in_order_before_close_returns(tmp_path):
    path = tmp_path / mapio.JOURNAL_FILE
    writer = JournalWriter(mapio.Journal(path, GRID))
    cells = list(GRID.indices())
    for i, idx in enumerate(cells):
        writer.append(Classification(idx, CellState.FREE if i % 2 else CellState.OCCUPIED))
    writer.close()
    _, changes = mapio.read_journal(path, GRID)
    assert [c.index for c in changes] == cells
    assert writer.written == len(cells)


def test_journal_writer_raises_a_failed_write(tmp_path):
    journal = mapio.Journal(tmp_path / mapio.JOURNAL_FILE, GRID)
    writer = JournalWriter(journal)
    journal._file.close()  # type: ignore[union-attr]  # the disk went away under it
    writer.append(Classification((0, 0, 0), CellState.FREE))
    with pytest.raises(ValueError):
        writer.close()


def test_no_automatic_collection_while_moving_on_the_real_clock_only():
    assert gc.isenabled()
    with paused_while_moving(real_clock=True):
        assert not gc.isenabled()
    assert gc.isenabled()
    with paused_while_moving(real_clock=False):
        assert gc.isenabled()


def test_realtime_scheduling_is_restored_and_says_what_it_got(monkeypatch):
    result: list[Scheduling] = []

    def body() -> None:
        before = os.sched_getscheduler(0)
        with realtime_thread() as got:
            result.append(got)
            if got.realtime:
                assert os.sched_getscheduler(0) == os.SCHED_FIFO
        assert os.sched_getscheduler(0) == before

    th = threading.Thread(target=body)
    th.start()
    th.join()
    assert result and result[0].describe()
    monkeypatch.setenv("HAPEX_REALTIME", "0")
    with realtime_thread() as got:
        assert not got.realtime and "HAPEX_REALTIME=0" in got.describe()


def test_doctor_says_whether_the_loop_may_run_real_time():
    from hapex.cli.doctor_findings import Status
    from hapex.cli.doctor_realtime import check_realtime
    from hapex.config import load_profile

    sim = load_profile("sim")
    ok = check_realtime(sim, lambda: Scheduling(True, "SCHED_FIFO", 20, "permitted"))
    assert ok[0].status is Status.OK and "priority 20" in ok[0].summary
    refused = Scheduling(False, "normal", detail="SCHED_FIFO not permitted: not allowed")
    info = check_realtime(sim, lambda: refused)
    assert info[0].status is Status.INFO and "not permitted" in info[0].summary
    assert "rtprio" in info[0].fix


def _policy() -> int:
    return os.sched_getscheduler(0)


@pytest.mark.skipif(not hasattr(os, "sched_getscheduler"), reason="Linux scheduling policies")
def test_the_loop_thread_is_real_time_while_a_move_runs_and_normal_at_rest():
    """The loop's thread holds SCHED_FIFO (where the run may use it) only inside a move: at
    rest, where the explorer plans inline, it runs under the normal policy, so a long plan
    never takes a core from another real-time loop on the machine."""
    import numpy as np

    from hapex.config import load_profile
    from hapex.core.kinematics import ArmModel
    from hapex.core.world import load_world
    from hapex.runtime.clock import RealClock
    from hapex.runtime.motion import MoveKind
    from hapex.runtime.rig import build_sim_rig
    from hapex.runtime.session import ready_configuration

    profile = load_profile("sim")
    model = ArmModel.from_profile(profile)
    clock = RealClock()
    rig = build_sim_rig(
        profile, load_world("empty"), clock, q0_rad=ready_configuration(model, profile), model=model
    )
    seen: dict[str, list[int]] = {"rest": [], "moving": []}
    commands = rig.pacer.set_command

    def spy(*args, **kwargs):
        seen["moving"].append(_policy())
        return commands(*args, **kwargs)

    rig.pacer.set_command = spy  # type: ignore[method-assign]

    async def scenario() -> None:
        async with rig:
            seen["rest"].append(_policy())
            target = rig.executor.tip_m() + np.array([0.0, 0.0, 0.02])
            await rig.executor.move_line(target, 0.05, MoveKind.JOG)
            seen["rest"].append(_policy())

    before = _policy()
    clock.run(scenario())
    assert _policy() == before
    assert clock.scheduling is not None
    assert seen["rest"] == [os.SCHED_OTHER, os.SCHED_OTHER]
    assert len(seen["moving"]) > 10
    want = os.SCHED_FIFO if clock.scheduling.realtime else os.SCHED_OTHER
    assert set(seen["moving"]) == {want}


@pytest.mark.skipif(not hasattr(os, "sched_getscheduler"), reason="Linux scheduling policies")
@pytest.mark.parametrize("realtime", [True, False])
def test_helper_threads_run_below_the_loop_where_the_run_is_real_time(tmp_path, realtime):
    """The journal writer and the live display's redraw thread share the interpreter's lock
    with the loop: where the run may use ``SCHED_FIFO`` they take it at the helper priority
    (no ordinary process preempts them while they hold the lock), never the loop's; where it
    may not, the normal policy."""
    import io

    from rich.console import Console
    from rich.text import Text

    from hapex.runtime.realtime import HELPER_PRIORITY, LOOP_PRIORITY, probe
    from hapex.ui.refresh import live_display

    got = probe()
    run_sched = got if realtime else Scheduling(False, "normal", detail="HAPEX_REALTIME=0")
    known: list[Scheduling | None] = [None]  # what the run knows: nothing until it starts
    want = (os.SCHED_FIFO, HELPER_PRIORITY) if run_sched.realtime else (os.SCHED_OTHER, 0)

    def policy_of(native_id: int) -> tuple[int, int]:
        return os.sched_getscheduler(native_id), os.sched_getparam(native_id).sched_priority

    writer = JournalWriter(mapio.Journal(tmp_path / mapio.JOURNAL_FILE, GRID), lambda: known[0])
    writer.append(Classification((0, 0, 0), CellState.FREE))  # before the run knows: normal
    known[0] = run_sched
    writer.append(Classification((1, 0, 0), CellState.FREE))
    deadline = 0
    while writer.written < 2 and deadline < 200:
        threading.Event().wait(0.01)
        deadline += 1
    assert writer.written == 2
    assert policy_of(writer._thread.native_id) == want  # type: ignore[arg-type]
    writer.close()

    seen: list[tuple[int, int]] = []

    def render() -> Text:
        seen.append((os.sched_getscheduler(0), os.sched_getparam(0).sched_priority))
        return Text("x")

    console = Console(file=io.StringIO(), force_terminal=True, width=40)
    with live_display(render, console, 50.0, lambda: run_sched):
        while len([s for s in seen if s == want]) < 3 and len(seen) < 500:
            threading.Event().wait(0.01)
    assert seen.count(want) >= 3, seen[-5:]
    assert all(prio != LOOP_PRIORITY for _, prio in seen)
