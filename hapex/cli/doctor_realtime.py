"""``hapex doctor``: may the control loop run under a real-time scheduling policy here?"""

from __future__ import annotations

from collections.abc import Callable

from drivers.kinova.native_lib import native_unavailable_reason
from hapex.cli.doctor_findings import Finding, Status
from hapex.config import ArmDriver, Profile
from hapex.runtime.realtime import (
    HELPER_PRIORITY,
    LOOP_PRIORITY,
    PACING_PRIORITY,
    Scheduling,
    probe,
)


def check_realtime(
    profile: Profile,
    probe_fn: Callable[[], Scheduling] = probe,
    native_fn: Callable[[], str | None] = native_unavailable_reason,
) -> list[Finding]:
    """The control loop's scheduling, then which Kinova pacer a real arm gets."""
    got = probe_fn()
    return [*_loop_finding(profile, got), check_pacer(profile, got, native_fn())]


def check_pacer(profile: Profile, got: Scheduling, native_missing: str | None) -> Finding:
    """Which pacer streams to a real arm (the compiled one, or the Python fallback) and under
    which policy: the compiled pacer needs no GIL; under SCHED_FIFO the kernel also runs it on
    time beside other processes (BENCHMARKS.md section 7: 0 of 3000 cycles missed beside a busy
    Python thread; under the normal policy on a loaded machine, cycles are missed)."""
    real_arm = profile.drivers.arm is ArmDriver.KINOVA_USB
    policy = (
        f"SCHED_FIFO priority {PACING_PRIORITY}"
        if got.realtime
        else f"the normal scheduling policy ({got.detail or got.policy})"
    )
    if native_missing is None:
        text = f"Kinova pacing: the compiled C pacer (its own pthread, no GIL), under {policy}"
        ok = got.realtime
    else:
        text = (
            f"Kinova pacing: the Python PacingThread (compiled pacer not used: {native_missing}),"
            f" under {policy}"
        )
        ok = False
    if ok:
        return Finding("kinova pacing", Status.OK, text)
    if not real_arm:
        return Finding("kinova pacing", Status.INFO, text + "; this profile's arm is simulated")
    fix = (
        "reinstall with a C compiler (make clean venv) so the compiled pacer is built"
        if native_missing is not None and "=0" not in native_missing
        else "allow SCHED_FIFO (see the real time finding)"
    )
    return Finding(
        "kinova pacing",
        Status.WARNING,
        text,
        "a busy machine or Python thread can make the 100 Hz stream miss cycles",
        fix,
    )


def _loop_finding(profile: Profile, got: Scheduling) -> list[Finding]:
    """SCHED_FIFO for the control loop and the Kinova pacing thread (hapex.runtime.realtime):
    ok where permitted; a warning on a real arm where not (it runs, but a loaded machine can
    make steps late: each brakes the arm and re-plans, repeated lateness stops the run)."""
    if got.realtime:
        return [
            Finding(
                "real time",
                Status.OK,
                f"SCHED_FIFO permitted: the control loop runs at priority {LOOP_PRIORITY} "
                f"while the arm moves (normal policy at rest, where it plans), "
                f"the Kinova pacing thread at {PACING_PRIORITY}, the run's journal, "
                f"recorder and live-view threads at {HELPER_PRIORITY}",
            )
        ]
    real_arm = profile.drivers.arm is not ArmDriver.MOCK
    if "HAPEX_REALTIME=0" in got.detail:
        return [Finding("real time", Status.INFO, "real-time scheduling off (HAPEX_REALTIME=0)")]
    return [
        Finding(
            "real time",
            Status.WARNING if real_arm else Status.INFO,
            f"the control loop runs under the normal scheduling policy ({got.detail})",
            "SCHED_FIFO needs root, CAP_SYS_NICE or an RLIMIT_RTPRIO above 0 (ulimit -r)",
            "allow it, e.g. `@realtime - rtprio 30` in /etc/security/limits.conf and your user "
            "in group realtime, or `sudo setcap cap_sys_nice+ep $(readlink -f .venv/bin/python)`",
        )
    ]
