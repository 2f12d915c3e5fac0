"""How much of a blocked descent's stick the run's contactless moves prove free (BENCHMARKS.md
6b, tenth session (probe); :mod:`hapex.core.free_sweeps`). One request of a box-family world is
answered alone (as tests/test_probe_family.py does); every probe and transit line move that
ended without a contact or a stop is recorded into a :class:`~hapex.core.free_sweeps.FreeSweeps`
(the stick's pose at each control step, from the joints recorded); then, for each stick
direction the answer used and each level of its descent, the first step of the leg that needs a
cell not known free is printed with those cells: which of the arm's parts meet each, and, where
only the stick does, whether the recorded sweeps cover the stick's part in it. A study script,
not part of the package. Usage (from the project root):

    nice -n 10 .venv/bin/python docs/free_cover.py SEED X Y     # e.g. 20 0.7358 -0.0611
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hapex.core.free_sweeps import FreeMargins, FreeSweeps  # noqa: E402
from hapex.core.map import ExplorationMap  # noqa: E402
from hapex.runtime.motion import MoveKind  # noqa: E402
from hapex.runtime.probe_directions import DirectionalProber, direction_deg  # noqa: E402
from hapex.sim.box_worlds import box_world  # noqa: E402
from tests.probe_helpers import probe_passes  # noqa: E402
from tests.simrig import grid, make_rig, profile  # noqa: E402

SHAPE = (6, 6, 4)


def stick_of(model, q):  # type: ignore[no-untyped-def]
    c = next(c for c in model.collision_capsules(np.asarray(q)) if c.name == "tool_stick")
    return np.asarray(c.a_m), np.asarray(c.b_m), float(c.radius_m)


def meets(cap, lo: np.ndarray, hi: np.ndarray) -> bool:  # type: ignore[no-untyped-def]
    a, b, r = np.asarray(cap.a_m), np.asarray(cap.b_m), float(cap.radius_m)
    pts = a + np.linspace(0.0, 1.0, 400)[:, None] * (b - a)
    return bool(np.linalg.norm(pts - np.clip(pts, lo, hi), axis=1).min() <= r)


def main() -> None:
    seed, at = int(sys.argv[1]), (float(sys.argv[2]), float(sys.argv[3]))
    g = grid(SHAPE)
    world, _requests = box_world(g, seed)
    rig, clock = make_rig(world, g)
    dp = DirectionalProber(rig, g, probe_passes(SHAPE), ExplorationMap(g))
    prof = profile()
    sweeps = FreeSweeps(
        FreeMargins.from_thresholds(
            prof.tool.stick_radius_m,
            prof.contact.lateral_threshold_n,
            prof.contact.axial_threshold_n,
            prof.sensor.contact_stiffness_n_per_m,
        )
    )
    ex = rig.executor
    cls = type(ex)
    original = cls.move_line
    counts = [0, 0]

    async def recorded(self, target, speed, kind, open_cells=frozenset(), **kw):  # type: ignore[no-untyped-def]
        i0 = len(self.trajectory)
        out = await original(self, target, speed, kind, open_cells, **kw)
        felt = out.contact is not None or out.stop is not None
        pts = self.trajectory[i0:]
        if kind in (MoveKind.PROBE, MoveKind.TRANSIT) and not felt and len(pts) > 1:
            st = [stick_of(rig.model, p.q_rad) for p in pts]
            counts[0] += 1
            counts[1] += sweeps.add_move(np.array([s[0] for s in st]), np.array([s[1] for s in st]))
        return out

    cls.move_line = recorded  # type: ignore[method-assign]

    async def body():  # type: ignore[no-untyped-def]
        async with rig:
            return await dp.answer(at, 0)

    ans = clock.run(body())
    print(f"answer: {ans.reason.value} {ans.elevation_m} {ans.detail[:160]}")
    print(
        f"contactless moves recorded {counts[0]}, pieces {counts[1]}, "
        f"free radius {1000 * sweeps.margins.free_radius_m:.1f} mm"
    )
    s = g.cell_size_m
    for k in sorted(set(dp.directions_used)):
        pr = dp.probers[k]
        plan = pr.choose_descent(at)
        if plan is None:
            continue
        for h in sorted(plan.levels(pr.in_reach), reverse=True):
            sw = plan.leg(pr.sweeps, h)
            opened = plan.leg_open(h)
            for p, cells in sw.steps:
                bad = sorted(c for c in cells if c not in opened and not dp.map.is_free(c))
                if not bad:
                    continue
                seed_q = pr.reach.q_of(plan.cell(min(h, plan.above_h - 1)))
                caps = pr.model.collision_capsules(pr.model.ik_tip(np.asarray(p), seed_q).q)
                out = []
                for c in bad:
                    lo = np.asarray(g.center_m(c)) - s / 2
                    hi = lo + s
                    parts = [cp.name for cp in caps if meets(cp, lo, hi)]
                    covered = None
                    if parts == ["tool_stick"]:
                        a, b, r = stick_of(pr.model, pr.model.ik_tip(np.asarray(p), seed_q).q)
                        covered = sweeps.covers_capsule(a, b, r, lo, hi)
                    out.append(f"{c} {dp.map.state(c).value} parts={parts} covered={covered}")
                print(f"{direction_deg(pr.model)} level {h}, step z {p[2]:.4f}: " + "; ".join(out))
                break


if __name__ == "__main__":
    main()
