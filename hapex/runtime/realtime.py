"""Real-time scheduling for the thread that runs the control loop, where the system permits it.

On a loaded machine the kernel may let a waking control loop wait behind other processes for
tens of milliseconds (measured: a 31 ms late step with eight other processes on two cores), and
no Python-level change helps with that. Linux's ``SCHED_FIFO`` policy lets the loop's thread
preempt ordinary processes the moment its timer fires. It needs root, ``CAP_SYS_NICE`` or an
``RLIMIT_RTPRIO`` above zero (``ulimit -r``; e.g. ``@realtime - rtprio 20`` in
``/etc/security/limits.conf``); where it is not permitted the loop runs under the normal policy
and the run says so. The kernel's real-time throttling (``/proc/sys/kernel/sched_rt_runtime_us``,
95% by default) keeps a runaway real-time thread from locking the machine.

The loop's thread holds the policy only while the arm moves (:func:`realtime_while`, entered
by every move of the executor); at rest it runs under the normal policy. At rest the explorer
plans, inline for up to hundreds of milliseconds: under ``SCHED_FIFO`` that computation would
take a core from every ordinary process, and from the real-time loop of any other run on the
machine, which a FIFO thread of equal priority does not preempt (measured: with three real-clock
runs on two cores, steps 36-98 ms late in the runs that were moving while another planned), and
a long one would run into the kernel's real-time throttling.

The run's helper threads that take the interpreter's lock while the arm moves (the journal
writer, the recorder, the live view's refresh) run under ``SCHED_FIFO`` at
:data:`HELPER_PRIORITY`, below the loop, where the run may use the policy
(:func:`helper_policy`). Under the normal policy such a thread can be preempted by any ordinary
process while it holds the lock, and the waking loop then waits for the lock until the kernel
gives that thread a core again: a priority inversion the loop's own policy cannot break. At
priority 1 no ordinary process preempts it, so it releases the lock within the interpreter's
switch interval; the loop (priority 20) still preempts it for the core.

Set ``HAPEX_REALTIME=0`` to run without it.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

#: Priority of the control loop's thread (1-99); the Kinova pacing thread runs one above.
LOOP_PRIORITY = 20
PACING_PRIORITY = LOOP_PRIORITY + 1
#: Priority of the run's helper threads that share the interpreter's lock with the loop.
HELPER_PRIORITY = 1


@dataclass(frozen=True)
class Scheduling:
    """The scheduling policy a thread got, and why."""

    realtime: bool
    policy: str
    priority: int = 0
    detail: str = ""

    def describe(self) -> str:
        text = f"{self.policy} priority {self.priority}" if self.realtime else self.policy
        return text + (f" ({self.detail})" if self.detail else "")


#: Where a helper thread started before the run finds its scheduling (``lambda: clock.scheduling``).
SchedulingSource = Callable[[], "Scheduling | None"]


def wanted() -> bool:
    return os.environ.get("HAPEX_REALTIME", "1").strip() not in ("0", "no", "off", "false")


def _fifo_available() -> bool:
    return hasattr(os, "sched_setscheduler") and hasattr(os, "SCHED_FIFO")


def probe() -> Scheduling:
    """Whether this process may use ``SCHED_FIFO`` (tried on this thread and undone)."""
    if not _fifo_available():
        return Scheduling(False, "normal", detail="no SCHED_FIFO on this system")
    if not wanted():
        return Scheduling(False, "normal", detail="HAPEX_REALTIME=0")
    before = os.sched_getscheduler(0)
    param = os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(LOOP_PRIORITY))
    except OSError as e:
        return Scheduling(False, "normal", detail=f"SCHED_FIFO not permitted: {e.strerror}")
    os.sched_setscheduler(0, before, param)
    return Scheduling(True, "SCHED_FIFO", LOOP_PRIORITY, "permitted")


@contextmanager
def realtime_thread(priority: int = LOOP_PRIORITY) -> Iterator[Scheduling]:
    """Run the calling thread under ``SCHED_FIFO`` for the block where permitted (restored
    after); yields what it got."""
    if not _fifo_available():
        yield Scheduling(False, "normal", detail="no SCHED_FIFO on this system")
        return
    if not wanted():
        yield Scheduling(False, "normal", detail="HAPEX_REALTIME=0")
        return
    before = os.sched_getscheduler(0)
    param = os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as e:
        yield Scheduling(False, "normal", detail=f"SCHED_FIFO not permitted: {e.strerror}")
        return
    try:
        yield Scheduling(True, "SCHED_FIFO", priority)
    finally:
        os.sched_setscheduler(0, before, param)


def normal_policy() -> None:
    """Put the calling thread under ``SCHED_OTHER`` if it has another policy: a thread inherits
    the policy of the thread that starts it, and a helper thread started from the control
    loop's thread must never share its real-time priority."""
    try:
        if os.sched_getscheduler(0) != os.SCHED_OTHER:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (AttributeError, OSError):
        pass


def helper_policy(scheduling: Scheduling | None) -> bool:
    """Put the calling helper thread under ``SCHED_FIFO`` at :data:`HELPER_PRIORITY` if
    ``scheduling`` (what :func:`probe` found for the run) permits real time, else under the
    normal policy (never the loop's priority it may have inherited). True if real time."""
    if scheduling is None or not scheduling.realtime or not _fifo_available():
        normal_policy()
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(HELPER_PRIORITY))
    except OSError:
        normal_policy()
        return False
    return True


@contextmanager
def realtime_while(scheduling: Scheduling | None) -> Iterator[None]:
    """The block (a move) on the calling thread under ``SCHED_FIFO`` at the loop's priority if
    ``scheduling`` (what :func:`probe` found for the run) permits it; the thread's own policy
    again after. Inside a block that already holds a real-time policy it changes nothing."""
    if scheduling is None or not scheduling.realtime:
        yield
        return
    try:
        if os.sched_getscheduler(0) != os.SCHED_OTHER:
            yield
            return
    except OSError:
        yield
        return
    with realtime_thread(scheduling.priority or LOOP_PRIORITY):
        yield
