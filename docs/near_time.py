"""Where the slow-down near cells not known free costs time (BENCHMARKS.md 3a, eleventh session
(bound)): every line move of `hapex explore --fast` whose stick passes near such a cell
(:mod:`hapex.runtime.motion.near_zones`), with what its reference takes capped in those
stretches against without them, by the move's kind and phase (a retract's leg, transits in the
grid, leaving, re-entering), by the nearest cell's state and how near, and by how much of the
near stretch re-flies a line the stick swept just before without a touch (same stick pose,
its tip within ``REFLOWN_OFF_M`` of that line). A study script, not part of the package; run
with `docs/` importable (explore_time.py beside it):

    nice -n 10 .venv/bin/python docs/near_time.py OUT.json -- explore --grid 10x10x6 --fast
"""

from __future__ import annotations

import functools
import json
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import explore_time as et  # noqa: E402

MOVES: list[dict[str, Any]] = []
CUR: list[dict[str, Any]] = []
SWEPT: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []  # a, b, stick a/b rel
CELLS: dict[int, list[tuple[tuple[int, int, int], str]]] = {}
RETRACT_CALL = [0]
REFLOWN_OFF_M = 0.001
POSE_OFF_M = 0.001


def _clearance_m(start, target, a_rel, b_rel, r, lo, hi) -> float:  # type: ignore[no-untyped-def]
    """Least distance (m) from the swept stick capsule to the box (sampled every 2 mm)."""
    n = max(2, int(np.ceil(np.linalg.norm(target - start) / 0.002)) + 1)
    tips = start + np.linspace(0, 1, n)[:, None] * (target - start)
    axis = a_rel + np.linspace(0, 1, 40)[:, None] * (b_rel - a_rel)
    pts = (tips[:, None, :] + axis[None]).reshape(-1, 3)
    d = np.linalg.norm(np.maximum(np.maximum(lo - pts, pts - hi), 0.0), axis=1)
    return float(d.min()) - r


def reflown_m(start, target, a_rel, b_rel) -> list[tuple[float, float]]:  # type: ignore[no-untyped-def]
    """Arc-length intervals of the line ``start`` -> ``target`` that lie on a line swept before
    without a touch, the stick in the same pose (each within a millimetre)."""
    d = target - start
    L = float(np.linalg.norm(d))
    if L < 1e-6:
        return []
    u = d / L
    out = []
    for p0, p1, a0, b0 in SWEPT:
        if np.linalg.norm(a0 - a_rel) > POSE_OFF_M or np.linalg.norm(b0 - b_rel) > POSE_OFF_M:
            continue
        s0, s1 = float((p0 - start) @ u), float((p1 - start) @ u)
        off0 = np.linalg.norm(p0 - start - s0 * u)
        off1 = np.linalg.norm(p1 - start - s1 * u)
        if max(off0, off1) > REFLOWN_OFF_M:
            continue
        lo, hi = max(0.0, min(s0, s1)), min(L, max(s0, s1))
        if hi > lo:
            out.append((lo, hi))
    out.sort()
    merged: list[list[float]] = []
    for lo, hi in out:
        if merged and lo <= merged[-1][1] + 1e-4:
            merged[-1][1] = max(merged[-1][1], hi)
        else:
            merged.append([lo, hi])
    return [(a, b) for a, b in merged]


def _minus(zones, cover, margin):  # type: ignore[no-untyped-def]
    """The zones less the covered intervals (each shrunk by ``margin`` at both ends)."""
    out = []
    for z0, z1 in zones:
        pieces = [(z0, z1)]
        for c0, c1 in cover:
            c0, c1 = c0 + margin, c1 - margin
            if c1 <= c0:
                continue
            nxt = []
            for a, b in pieces:
                if c1 <= a or c0 >= b:
                    nxt.append((a, b))
                    continue
                if c0 > a:
                    nxt.append((a, c0))
                if c1 < b:
                    nxt.append((c1, b))
            pieces = nxt
        out.extend(pieces)
    return tuple((a, b) for a, b in out if b - a > 1e-6)


def install() -> None:
    from hapex.core.map import CellState
    from hapex.core.reference import LineReference, SlowZones
    from hapex.runtime.explorer import explorer, near_space, retract
    from hapex.runtime.motion import executor, line, near_zones
    from hapex.runtime.motion.speed_profile import stick_from_tip

    orig_space = near_space.near_space

    def space(core):  # type: ignore[no-untyped-def]
        sp = orig_space(core)
        if sp is not None:
            cells = [
                (c, core.map.state(c).value)
                for c in core.grid.indices()
                if core.map.state(c) is not CellState.FREE
            ]
            CELLS[id(sp)] = cells
        return sp

    near_space.near_space = space  # type: ignore[assignment]
    retract.near_space = space  # type: ignore[attr-defined]
    orig_zones = near_zones.near_zones

    def zones(ex, q, start_m, target_m, near):  # type: ignore[no-untyped-def]
        z = orig_zones(ex, q, start_m, target_m, near)
        if z is not None and CUR:
            start, target = np.asarray(start_m, float), np.asarray(target_m, float)
            a_rel, b_rel, r = stick_from_tip(ex, q)
            cells = CELLS.get(id(near), [])
            near_cells = []
            for (c, st), lo, hi in zip(cells, near.lo_m, near.hi_m):
                cl = _clearance_m(start, target, a_rel, b_rel, r, lo, hi)
                if cl < near.within_m + 0.004:
                    near_cells.append((c, st, round(cl, 4)))
            cover = reflown_m(start, target, a_rel, b_rel)
            CUR[-1]["near"].append(
                {"zones": z.intervals_m, "speed": z.speed_mps, "cells": near_cells,
                 "cover": cover, "L": float(np.linalg.norm(target - start)),
                 "minus_reflown": _minus(z.intervals_m, cover, ex.boundary_margin_m)}
            )  # fmt: skip
            CUR[-1]["pending_zone"] = z
        return z

    line.near_zones = zones  # type: ignore[attr-defined]

    class Ref(LineReference):
        def __init__(self, p_start, p_target, limits, *a, slow=None, **kw):  # type: ignore[no-untyped-def]
            super().__init__(p_start, p_target, limits, *a, slow=slow, **kw)
            if CUR and slow is not None and CUR[-1].get("pending_zone") is slow:
                rec = CUR[-1]["near"][-1]
                base = LineReference(p_start, p_target, limits)
                alt = rec["minus_reflown"]
                alt_ref = LineReference(
                    p_start, p_target, limits, slow=SlowZones(slow.speed_mps, alt) if alt else None
                )
                rec["dt_s"] = float(self.duration_s - base.duration_s)
                rec["dt_reflown_s"] = float(alt_ref.duration_s - base.duration_s)
                CUR[-1]["pending_zone"] = None

    line.LineReference = Ref  # type: ignore[misc]
    move_line = executor.MotionExecutor.move_line

    @functools.wraps(move_line)
    async def timed(self, target_m, speed_mps, kind, *a, **kw):  # type: ignore[no-untyped-def]
        q = self.measured_q()
        a_rel, b_rel, _ = stick_from_tip(self, q)
        rec: dict[str, Any] = {
            "t0": self.clock.now_s(), "kind": getattr(kind, "value", kind),
            "stack": list(et.STACK), "near": [], "retract_call": RETRACT_CALL[0],
            "has_near": kw.get("near") is not None,
        }  # fmt: skip
        CUR.append(rec)
        try:
            out = await move_line(self, target_m, speed_mps, kind, *a, **kw)
            rec.update(t1=self.clock.now_s(), L=out.path_length_m, reached=out.reached,
                       contact=out.contact is not None)  # fmt: skip
            if rec["kind"] != "retract":
                pts = [np.asarray(out.start_m, float)] + [
                    np.asarray(p, float) for p in out.passed_m
                ]
                end = out.contact_tip_m if out.contact_tip_m is not None else out.end_m
                pts.append(np.asarray(end, float))
                for p0, p1 in zip(pts, pts[1:]):
                    SWEPT.append((p0, p1, a_rel, b_rel))
            return out
        finally:
            CUR.pop()
            MOVES.append(rec)

    executor.MotionExecutor.move_line = timed  # type: ignore[method-assign]
    orig_retract = explorer.Explorer._retract

    async def retract_(self, *a, **kw):  # type: ignore[no-untyped-def]
        RETRACT_CALL[0] += 1
        return await orig_retract(self, *a, **kw)

    explorer.Explorer._retract = retract_  # type: ignore[method-assign]


def move_class(m: dict[str, Any], legs: dict[int, int]) -> str:
    kind, parts = m["kind"], set(m["stack"])
    if kind == "retract":
        leg = "via leg" if legs.get(m["retract_call"], 1) > 1 and m["leg"] == 0 else "main leg"
        who = next(
            (w for w in ("_probe_through", "on_transit_touch", "_probe", "_enter", "enter_free")
             if w in parts), "other")  # fmt: skip
        return f"retract {leg} ({who})"
    return et.phase(tuple(m["stack"]) + (f"line:{kind}",))


def report(path: str) -> None:
    legs: dict[int, int] = defaultdict(int)
    for m in MOVES:
        if m["kind"] == "retract" and m["near"] and "_retract" in m["stack"]:
            m["leg"] = legs[m["retract_call"]]
            legs[m["retract_call"]] += 1
        else:
            m["leg"] = 0
    rows: dict[str, list[float]] = defaultdict(lambda: [0, 0.0, 0.0, 0.0, 0.0])
    why: dict[str, list[float]] = defaultdict(lambda: [0, 0.0])
    for m in MOVES:
        if not m["near"]:
            continue
        cls = move_class(m, legs)
        dt = sum(n.get("dt_s", 0.0) for n in m["near"])
        dtr = sum(n.get("dt_reflown_s", 0.0) for n in m["near"])
        zl = sum(b - a for n in m["near"][:1] for a, b in n["zones"])
        r = rows[cls]
        r[0] += 1
        r[1] += dt
        r[2] += dtr
        r[3] += zl
        r[4] += sum(b - a for n in m["near"][:1] for a, b in n["cover"])
        cells = m["near"][0]["cells"]
        if cells:
            c = min(cells, key=lambda x: x[2])
            band = (
                "<6 mm"
                if c[2] < 0.006
                else "<12 mm"
                if c[2] < 0.012
                else "<18 mm"
                if c[2] < 0.018
                else ">=18 mm"
            )
            w = why[f"{c[1]:9s} nearest {band}"]
            w[0] += 1
            w[1] += dt
    table = {
        k: {"moves": v[0], "slow_s": round(v[1], 1), "slow_if_reflown_exempt_s": round(v[2], 1),
            "zone_m": round(v[3], 2), "reflown_m": round(v[4], 2)}
        for k, v in sorted(rows.items(), key=lambda x: -x[1][1])
    }  # fmt: skip
    wtable = {k: {"moves": v[0], "slow_s": round(v[1], 1)} for k, v in sorted(why.items())}
    with open(path, "w") as f:
        json.dump({"by_move": table, "by_cell": wtable, "moves": [
            {k: v for k, v in m.items() if k not in ("pending_zone",)} for m in MOVES if m["near"]
        ]}, f, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))  # fmt: skip
    tot = sum(v[1] for v in rows.values())
    totr = sum(v[2] for v in rows.values())
    print(f"{'class':60s} moves  slow s  if re-flown exempt  zone m  re-flown m")
    for k, v in table.items():
        print(f"{k:60s} {v['moves']:5d} {v['slow_s']:7.1f} {v['slow_if_reflown_exempt_s']:7.1f}"
              f" {v['zone_m']:7.2f} {v['reflown_m']:7.2f}")  # fmt: skip
    print(f"{'total':60s}       {tot:7.1f} {totr:7.1f}")
    for k, v in wtable.items():
        print(f"  {k:40s} {v['moves']:5d} {v['slow_s']:7.1f}")


def _report_both(out_json: str) -> None:
    et.report(out_json + ".phases.json")
    report(out_json)


if __name__ == "__main__":
    et.study_main(install, _report_both)
