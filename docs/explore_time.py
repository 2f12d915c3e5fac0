"""Where the simulated time of `hapex explore --fast` goes against its 1.3 x budget (BENCHMARKS.md
3a, ninth session): every straight move and joint move, and the time at rest, charged to the
explorer's phase it ran in (entering a group, the planner's transits and probes, what is left,
leaving, turns inside the grid, re-entries, through probes), beside the share of the budget its
lines earn (1.3 x length / probe speed). A study script, not part of the package. Usage (from
the project root; the arguments after `--` are `hapex`'s):

    nice -n 10 .venv/bin/python docs/explore_time.py OUT.json -- explore --grid 10x10x6 --fast
"""

from __future__ import annotations

import functools
import json
import sys
from collections import defaultdict

import numpy as np

STACK: list[str] = []
TIME: dict[tuple[str, ...], float] = defaultdict(float)
LINE_M: dict[tuple[str, ...], float] = defaultdict(float)
COUNT: dict[tuple[str, ...], int] = defaultdict(int)
CLOCK: list[object] = []
LAST = [0.0]
JOINT_MOVES: list[dict[str, object]] = []


def now() -> float:
    return CLOCK[0].now_s() if CLOCK else 0.0  # type: ignore[attr-defined]


def tick() -> None:
    t = now()
    TIME[tuple(STACK)] += t - LAST[0]
    LAST[0] = t


def _clock_of(args: tuple[object, ...]) -> None:
    if CLOCK:
        return
    for a in args:
        for o in (getattr(getattr(a, "rig", None), "clock", None), getattr(a, "clock", None)):
            if o is not None and hasattr(o, "now_s"):
                CLOCK.append(o)
                LAST[0] = o.now_s()
                return


def wrap(owner: object, name: str, label: str | None = None, line: bool = False) -> None:
    f = getattr(owner, name)

    @functools.wraps(f)
    async def w(*args, **kw):  # type: ignore[no-untyped-def]
        _clock_of(args)
        tick()
        lb = label or name
        if line:
            kind = args[3] if len(args) > 3 else kw.get("kind")
            lb = f"line:{getattr(kind, 'value', kind)}"
        STACK.append(lb)
        key = tuple(STACK)
        COUNT[key] += 1
        try:
            out = await f(*args, **kw)
            if line:
                LINE_M[key] += float(out.path_length_m)
            return out
        finally:
            tick()
            STACK.pop()

    setattr(owner, name, w)


def install() -> None:
    from hapex.runtime import inside_turn, joint_touch, passes, probe_left, retare, transit_touch
    from hapex.runtime.explorer import explorer, probe, retract
    from hapex.runtime.motion import executor, joints, stops

    wrap(executor.MotionExecutor, "move_line", line=True)
    orig_mj = joints.move_joints

    async def mj(ex, q, *a, **kw):  # type: ignore[no-untyped-def]
        _clock_of((ex,))
        tick()
        STACK.append("joints:back" if kw.get("retract") else "joints")
        COUNT[tuple(STACK)] += 1
        t0, q0 = now(), ex.measured_q()
        dq = np.degrees(ex.model.joint_delta(q0, np.asarray(q, float)))
        try:
            return await orig_mj(ex, q, *a, **kw)
        finally:
            JOINT_MOVES.append(
                {"t_s": t0, "dt_s": now() - t0, "in": " > ".join(STACK[:-1]),
                 "dq_deg": [round(float(v), 1) for v in dq]}
            )  # fmt: skip
            tick()
            STACK.pop()

    for mod in (joints, retract, joint_touch, inside_turn):
        if hasattr(mod, "move_joints"):
            mod.move_joints = mj  # type: ignore[attr-defined]
    orig_still = stops.wait_until_still

    async def still(ex, quiet_s=0.05):  # type: ignore[no-untyped-def]
        tick()
        STACK.append("at rest")
        try:
            return await orig_still(ex, quiet_s)
        finally:
            tick()
            STACK.pop()

    stops.wait_until_still = still
    wrap(retare, "retare_if_turned", "re-tare")
    probe.retare_if_turned = retare.retare_if_turned  # type: ignore[attr-defined]
    for n in (
        "run", "leave_grid", "_enter", "enter_free", "_go_to_front", "_transit_to", "_probe",
        "_probe_through", "probe_from_above", "_retract", "probe_planned",
    ):  # fmt: skip
        wrap(explorer.Explorer, n)
    wrap(probe_left, "probe_what_is_left", "left")
    wrap(probe_left, "reenter_towards", "reenter")
    from hapex.runtime import final_check

    final_check.reenter_towards = probe_left.reenter_towards  # type: ignore[attr-defined]
    passes.probe_what_is_left = probe_left.probe_what_is_left  # type: ignore[attr-defined]
    wrap(inside_turn, "turn_inside_towards", "turn inside")
    wrap(inside_turn, "leave_turning", "turn inside")
    passes.turn_inside_towards = inside_turn.turn_inside_towards  # type: ignore[attr-defined]
    passes.leave_turning = inside_turn.leave_turning  # type: ignore[attr-defined]
    wrap(joint_touch, "on_joint_touch")
    wrap(transit_touch, "on_transit_touch")


def phase(stack: tuple[str, ...]) -> str:
    """The class a stretch of time is charged to."""
    leaf, parts = (stack[-1] if stack else ""), set(stack)
    if leaf.startswith("joints"):
        if "turn inside" in parts:
            return "joint moves: turns inside the grid"
        if "reenter" in parts:
            return "joint moves: turns to re-enter at the same direction"
        if leaf == "joints:back" or "on_joint_touch" in parts:
            return "joint moves: back after a stop"
        return "joint moves: turns between direction groups"
    if leaf == "at rest" or "re-tare" in parts:
        return "at rest: after a stop, re-tares"
    if not leaf.startswith("line:"):
        return "other"
    kind = leaf[5:]
    if "_probe_through" in parts:
        return f"lines: through probes ({kind})"
    if kind == "retract":
        return "lines: retracts"
    if "turn inside" in parts:
        return "lines: around turns inside the grid"
    if "reenter" in parts:
        return "lines: leaving and entering to re-enter"
    if stack[0] == "leave_grid":
        return "lines: leaving the grid between groups"
    if "_enter" in parts or "enter_free" in parts:
        return "lines: entering at a group's start"
    if kind == "probe":
        return "lines: probes"
    return "lines: transits to what is left" if "left" in parts else "lines: planner's transits"


def report(path: str, probe_speed_mps: float = 0.10) -> None:
    rows: dict[str, list[float]] = defaultdict(lambda: [0.0, 0.0, 0.0])
    for key, t in TIME.items():
        r = rows[phase(key)]
        r[0] += t
        r[1] += LINE_M.get(key, 0.0)
        r[2] += COUNT.get(key, 0) if key and key[-1].startswith(("line:", "joints")) else 0
    table = {
        name: {"time_s": round(t, 2), "line_m": round(m, 3), "moves": int(n),
               "budget_s": round(1.3 * m / probe_speed_mps, 2),
               "over_s": round(t - 1.3 * m / probe_speed_mps, 2)}
        for name, (t, m, n) in sorted(rows.items(), key=lambda x: -(x[1][0] - 13 * x[1][1]))
    }  # fmt: skip
    with open(path, "w") as f:
        json.dump({"total_s": sum(TIME.values()), "phases": table, "joint_moves": JOINT_MOVES}, f)
    for name, r in table.items():
        print(f"{name:55s} {r['time_s']:8.1f} s {r['line_m']:7.2f} m {r['over_s']:+8.1f} s")


def run_hapex(args: list[str]) -> None:
    """``hapex`` with ``args``, its exit swallowed (the report follows it either way)."""
    from hapex.cli.app import run

    sys.argv = ["hapex", *args]
    try:
        run()
    except SystemExit:
        pass


def study_main(install_more, report_more) -> None:  # type: ignore[no-untyped-def]
    """``SCRIPT OUT.json -- HAPEX-ARGS``: this module's wrappers and ``install_more()``, the run,
    then ``report_more(OUT.json)`` (a study script beside this one)."""
    out_json = sys.argv[1]
    assert sys.argv[2] == "--"
    install()
    install_more()
    try:
        run_hapex(sys.argv[3:])
    finally:
        report_more(out_json)


if __name__ == "__main__":
    study_main(lambda: None, report)
