"""A transit slows where its stick passes near space not known free: a sliver of a real
obstacle reaching into a cell held free is met at a probe's entry speed and the stop fits the
overtravel budget (at transit speed it does not: 2-4 times the budget, BENCHMARKS 3c)."""

from __future__ import annotations

import numpy as np
from simrig import grid, make_rig, model, run_on, solve, true_q

from hapex.core.grid import Index
from hapex.core.kinematics import Part
from hapex.core.map import CellState, ExplorationMap
from hapex.core.swept_clearance import near_intervals_m
from hapex.core.world import Box, World
from hapex.runtime.motion import MoveKind
from hapex.runtime.motion.near_zones import NearSpace


def _stick_rel(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    m = model()
    tip = m.fk_tip(q)[:3, 3]
    cap = next(c for c in m.collision_capsules(q) if c.part is Part.STICK)
    return np.asarray(cap.a_m) - tip, np.asarray(cap.b_m) - tip, float(cap.radius_m)


def _brute_near(start, target, a_rel, b_rel, r, lo, hi, within, n=2000) -> np.ndarray:  # type: ignore[no-untyped-def]
    s = np.linspace(0.0, 1.0, n)
    near = np.zeros(n, dtype=bool)
    axis = a_rel + np.linspace(0.0, 1.0, 400)[:, None] * (b_rel - a_rel)
    for k, t in enumerate(s):
        pts = start + t * (target - start) + axis
        d = np.linalg.norm(np.maximum(np.maximum(lo - pts, pts - hi), 0.0), axis=1)
        near[k] = float(d.min()) - r < within
    return s * float(np.linalg.norm(target - start)), near


def test_the_near_stretches_cover_every_point_nearer_than_the_limit() -> None:
    g = grid((10, 10, 6))
    start = np.asarray(g.center_m((2, 4, 2)))
    target = np.asarray(g.center_m((7, 4, 2)))
    a_rel, b_rel, r = _stick_rel(solve(start))
    lo, hi = (np.asarray(v) for v in g.cell_bounds_m((5, 4, 3)))  # beside the line, deeper
    half_m = g.cell_size_m / 2.0
    for offset_m in (0.0, 0.01, 0.02):  # the line moved towards the cell
        s0, s1 = start + [offset_m, 0, 0], target + [offset_m, 0, 0]
        got = near_intervals_m(s0, s1, a_rel, b_rel, r, lo[None], hi[None], 0.02)
        s, near = _brute_near(s0, s1, a_rel, b_rel, r, lo, hi, 0.02)
        covered = np.array([any(a <= x <= b for a, b in got) for x in s])
        assert not np.any(near & ~covered), offset_m  # nothing near is left out
        assert np.any(near) == bool(got)
        if got:  # and the stretches are not much longer than the near part (the sampling's slack)
            assert sum(b - a for a, b in got) <= float(np.sum(near)) * (s[1] - s[0]) + 0.02
    # A centre line stays half a cell less the radius from the neighbour's face: not near at
    # that limit, near at a larger one.
    # (the stick, yawed and pitched, trails away from the cell behind the line)
    limit_m = half_m - r - 0.004  # less the sampling's slack
    assert near_intervals_m(start, target, a_rel, b_rel, r, lo[None], hi[None], limit_m) == ()
    assert near_intervals_m(start, target, a_rel, b_rel, r, lo[None], hi[None], half_m) != ()


def _sliver_transit(near: bool) -> tuple[float, float, float]:
    """A transit along +y 15 mm from the face of the cell (5, 4, 3) behind the line, whose box
    reaches 25 mm out of it into the free cell (5, 4, 2): (speed at the contact, overtravel,
    the lateral force detected)."""
    g = grid((10, 10, 6))
    n_lo, n_hi = (np.asarray(v) for v in g.cell_bounds_m((5, 4, 3)))
    sliver = Box(
        (n_lo[0] - 0.025, n_lo[1] + 0.02, n_lo[2] - 0.2), (n_hi[0], n_hi[1], n_hi[2] + 0.2), "s"
    )
    x_m = n_lo[0] - 0.015  # the tip's depth: 15 mm in front of the cell's face
    start = np.asarray(g.center_m((2, 4, 2)))
    start[0] = x_m
    target = np.asarray(g.center_m((7, 4, 2)))
    target[0] = x_m
    rig, clock = make_rig(World("sliver", (sliver,)), None, solve(start))
    within_m = g.cell_size_m / 2.0 - rig.profile.tool.stick_radius_m
    space = NearSpace(n_lo[None], n_hi[None], within_m, rig.profile.motion.probe_speed_mps)
    out = run_on(
        rig,
        clock,
        lambda: rig.executor.move_line(target, 0.2, MoveKind.TRANSIT, near=space if near else None),
    )
    assert out.contact is not None
    assert out.contact_speed_mps is not None
    rest = model().fk_tip(true_q(rig))[:3, 3]
    return (
        out.contact_speed_mps,
        float(np.linalg.norm(rest - out.contact_tip_m)),
        out.contact.lateral_n,
    )


def test_a_transit_meets_a_sliver_beside_it_at_probe_speed_and_stops_within_the_budget() -> None:
    budget = 0.005
    fast_speed, fast_over, _ = _sliver_transit(near=False)
    slow_speed, slow_over, _ = _sliver_transit(near=True)
    assert fast_speed > 0.15 and fast_over > budget  # what the slow-down is for
    assert slow_speed <= 0.1 * 1.05 and slow_over <= budget


def test_the_space_named_is_every_cell_not_known_free() -> None:
    from types import SimpleNamespace

    from hapex.config import load_profile
    from hapex.runtime.explorer.near_space import near_space

    g = grid((3, 2, 2))
    m = ExplorationMap(g)
    free: list[Index] = [c for c in g.indices() if c != (1, 1, 1) and c != (0, 0, 1)]
    for c in free:
        m.classify(c, CellState.FREE)
    prof = load_profile("sim")
    core = SimpleNamespace(rig=SimpleNamespace(profile=prof), grid=g, map=m, probe_speed_mps=0.1)
    space = near_space(core)  # type: ignore[arg-type]
    assert space is not None and len(space.lo_m) == 2
    assert space.within_m == g.cell_size_m / 2 - prof.tool.stick_radius_m


def _sliver_probe(near: bool) -> tuple[float, float]:
    """A probe along +x from the centre of (5, 4, 0) into (5, 4, 2), its line 15 mm from the
    face of the neighbour (6, 4, 1), whose box reaches 25 mm out into (5, 4, 1), the cell the
    probe crosses before its target: (speed at the contact, overtravel)."""
    from hapex.core.boundary import Boundary

    g = grid((10, 10, 6))
    n_lo, n_hi = (np.asarray(v) for v in g.cell_bounds_m((6, 4, 1)))
    sliver = Box((n_lo[0], n_lo[1] - 0.025, n_lo[2] - 0.2), (n_hi[0], n_hi[1], n_hi[2] + 0.2), "s")
    y_m = n_lo[1] - 0.015
    start = np.asarray(g.center_m((5, 4, 0)))
    target = np.asarray(g.center_m((5, 4, 2)))
    start[1] = target[1] = y_m
    t_lo, t_hi = g.cell_bounds_m((5, 4, 2))
    rig, clock = make_rig(World("sliver", (sliver,)), None, solve(start))
    speed = rig.profile.motion.probe_speed_mps
    within_m = g.cell_size_m / 2.0 - rig.profile.tool.stick_radius_m
    space = NearSpace(n_lo[None], n_hi[None], within_m, speed)
    out = run_on(
        rig,
        clock,
        lambda: rig.executor.move_line(
            target,
            0.2,
            MoveKind.PROBE,
            frozenset({(5, 4, 2)}),
            boundary=Boundary(tuple(t_lo), tuple(t_hi), speed),  # type: ignore[arg-type]
            near=space if near else None,
        ),
    )
    assert out.contact is not None and out.contact_speed_mps is not None
    rest = model().fk_tip(true_q(rig))[:3, 3]
    return out.contact_speed_mps, float(np.linalg.norm(rest - out.contact_tip_m))


def test_a_probe_meets_a_sliver_before_its_target_cell_at_the_entry_speed() -> None:
    # The launch cell's far half and the cells a probe crosses before its target were swept
    # only up to their centres: a neighbour's sliver there is met before the stick enters the
    # target cell, where the boundary's cap starts.
    budget = 0.005
    fast_speed, fast_over = _sliver_probe(near=False)
    slow_speed, slow_over = _sliver_probe(near=True)
    assert fast_speed > 0.11 and fast_over > slow_over  # what the near zones add to a probe
    assert slow_speed <= 0.1 * 1.05 and slow_over <= budget
