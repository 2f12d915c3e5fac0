"""Where a probe line's time goes against its share of the 1.3 x budget (BENCHMARKS.md 3a, tenth
session (bound)): every probe line of `hapex explore --fast` (not the through probes) split
into what a lone reference over its length at the profile's path limits takes (0.1 m/s,
0.64 m/s^2, 10 m/s^3), what the path acceleration lowered by the joints' share adds, what the
speed cap inside unknown cells adds (the speed whose stop fits the overtravel budget,
:func:`hapex.core.boundary.speed_within_stop_m`), what the plan's pieces and blends add
(transit speed up to the stick's entry, a chain's extensions), and the time after the last
reference ended (the end settle; after a contact, the stop and the wait for rest). A study
script, not part of the package; run with `docs/` importable (explore_time.py beside it):

    nice -n 10 .venv/bin/python docs/probe_line_time.py OUT.json -- explore --grid 10x10x6 --fast
"""

from __future__ import annotations

import functools
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import explore_time as et  # noqa: E402

MOVES: list[dict[str, Any]] = []
CUR: list[dict[str, Any]] = []


def lone_s(length_m: float, speed: float = 0.10, accel: float = 0.64, jerk: float = 10.0) -> float:
    """A lone reference from rest to rest over ``length_m`` at those path limits."""
    from hapex.core.reference import LineReference, PathLimits

    if length_m < 1e-6:
        return 0.0
    ref = LineReference(np.zeros(3), np.array([length_m, 0, 0]), PathLimits(speed, accel, jerk))
    return float(ref.duration_s)


def install() -> None:
    from hapex.core import reference
    from hapex.runtime.motion import executor, speed_profile

    plan = reference.LineReference._plan

    def planned(self, p0, v0, a0, p1, slow):  # type: ignore[no-untyped-def]
        plan(self, p0, v0, a0, p1, slow)
        if CUR:
            rec = CUR[-1]
            now = rec["clock"].now_s()
            rec["refs"].append((now, float(self.duration_s), float(self.limits.accel_mps2)))

    reference.LineReference._plan = planned  # type: ignore[method-assign]
    probe_plan = speed_profile.probe_plan

    def capped(*a, **kw):  # type: ignore[no-untyped-def]
        p = probe_plan(*a, **kw)
        if CUR and p.zones is not None:
            CUR[-1]["caps"].append(float(p.speed_mps))
        return p

    speed_profile.probe_plan = capped  # type: ignore[assignment]
    from hapex.runtime.motion import line

    line.probe_plan = capped  # type: ignore[attr-defined]
    move_line = executor.MotionExecutor.move_line

    @functools.wraps(move_line)
    async def timed(self, target_m, speed_mps, kind, *a, **kw):  # type: ignore[no-untyped-def]
        rec: dict[str, Any] = {
            "clock": self.clock, "t0": self.clock.now_s(), "kind": getattr(kind, "value", kind),
            "stack": list(et.STACK), "refs": [], "caps": [],
        }  # fmt: skip
        CUR.append(rec)
        try:
            out = await move_line(self, target_m, speed_mps, kind, *a, **kw)
            rec.update(t1=self.clock.now_s(), L=out.path_length_m, reached=out.reached)
            return out
        finally:
            CUR.pop()
            rec.pop("clock")
            MOVES.append(rec)

    executor.MotionExecutor.move_line = timed  # type: ignore[method-assign]


def split(path: str) -> dict[str, dict[str, float]]:
    out: dict[str, dict[str, float]] = {}
    for name, want in (("reached", True), ("stopped (contacts, refusals)", False)):
        t = dict.fromkeys(("lines", "time_s", "line_m", "budget_s", "lone_s", "accel_s",
                           "cap_s", "pieces_s", "after_s"), 0.0)  # fmt: skip
        for m in MOVES:
            if m["kind"] != "probe" or "_probe_through" in m["stack"] or "t1" not in m:
                continue
            if m["reached"] is not want or not m["refs"]:
                continue
            length, acc = float(m["L"]), m["refs"][0][2]
            cap = min([0.1, *m["caps"]])
            t_end = m["refs"][-1][0] + m["refs"][-1][1]  # the last reference at rest
            t_ref = min(t_end, m["t1"]) - m["t0"]
            l0, l1, l2 = lone_s(length), lone_s(length, accel=acc), lone_s(length, cap, acc)
            t["lines"] += 1
            t["time_s"] += m["t1"] - m["t0"]
            t["line_m"] += length
            t["budget_s"] += 13.0 * length
            t["lone_s"] += l0
            t["accel_s"] += l1 - l0
            t["cap_s"] += l2 - l1
            t["pieces_s"] += t_ref - l2
            t["after_s"] += m["t1"] - m["t0"] - t_ref
        out[name] = {k: round(v, 2) for k, v in t.items()}
    caps = [min([0.1, *m["caps"]]) for m in MOVES if m["kind"] == "probe" and m["caps"]]
    if caps:
        below = float(np.mean(np.array(caps) < 0.077))  # 0.1 / 1.3: no line meets its share
        out["caps_mps"] = {"median": round(float(np.median(caps)), 4), "below_0.077": below}
    with open(path, "w") as f:
        json.dump(out, f, indent=1)
    for k, v in out.items():
        print(k, v)
    return out


if __name__ == "__main__":
    et.study_main(install, split)
