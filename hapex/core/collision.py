"""The collision scene: what the arm, tool and stick may not touch (python-fcl).

Obstacles are the robot body (a box) and one box per grid cell that is not known free
(unknown, occupied, out of reach, blocked). The target cell of a probe is open to the stick
only: the arm links and the tool handle may never enter a cell not known free, the stick may
enter just the one cell being explored. Space outside the grid is taken as known free (the
thesis's assumption: the robot came from there).

Obstacles are identified in fcl callbacks by their translation (cell centre or body centre),
because python-fcl hands new wrapper objects to callbacks.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Iterable, Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any, Protocol

import fcl
import numpy as np

from hapex.core.answer_memo import AnswerMemo
from hapex.core.collision_memo import ClearMemo
from hapex.core.collision_screen import (
    SCREEN_FINE_STEP_M,
    SCREEN_MARGIN_M,
    bounding_boxes,
    cell_clearance_m,
    cell_ranges,
)
from hapex.core.grid import GridSpec, Index

BODY = "robot_body"

# How far beyond a capsule's bounding box the memo's clearance looks (hapex/core/
# collision_memo.py): the most a capsule cleared in the grid may move before it is screened
# again.
MEMO_REACH_M = 0.03


class CapsuleLike(Protocol):
    """A capsule between points ``a_m`` and ``b_m`` (base frame) of radius ``radius_m``."""

    @property
    def name(self) -> str: ...

    @property
    def a_m(self) -> Any: ...

    @property
    def b_m(self) -> Any: ...

    @property
    def radius_m(self) -> float: ...

    @property
    def part(self) -> Enum: ...


@dataclass(frozen=True)
class Hit:
    """One predicted contact: which capsule, against which obstacle (a cell or the body)."""

    capsule: str
    obstacle: Index | str


@dataclass(frozen=True)
class CollisionReport:
    hits: tuple[Hit, ...] = ()

    @property
    def collides(self) -> bool:
        return bool(self.hits)

    def describe(self) -> str:
        if not self.hits:
            return "no collision"
        parts = [f"{h.capsule} with {_obstacle_name(h.obstacle)}" for h in self.hits[:4]]
        more = f" (+{len(self.hits) - 4} more)" if len(self.hits) > 4 else ""
        return "; ".join(parts) + more


def _obstacle_name(ob: Index | str) -> str:
    return ob if isinstance(ob, str) else f"cell {ob}"


def _rotation_z_to(direction: np.ndarray) -> np.ndarray:
    """A rotation taking the local z axis to the unit vector ``direction`` (closed-form
    Rodrigues for the axis z x d; plain floats, as this runs for every capsule every step)."""
    dx, dy, dz = float(direction[0]), float(direction[1]), float(direction[2])
    if dz < -1.0 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    k = 1.0 / (1.0 + dz)
    return np.array(
        [
            [1.0 - dx * dx * k, -dx * dy * k, dx],
            [-dx * dy * k, 1.0 - dy * dy * k, dy],
            [-dx, -dy, dz],
        ]
    )


class CollisionScene:
    """Body box plus one box per not-known-free cell, checked against capsules.

    ``stick_parts`` names the capsule part values that belong to the stick (allowed into the
    open cell); ``body_exempt`` names capsules mounted on the body (base, shoulder) that may
    touch it.
    """

    def __init__(
        self,
        grid: GridSpec | None,
        body_min_m: Sequence[float] | np.ndarray,
        body_max_m: Sequence[float] | np.ndarray,
        stick_parts: Iterable[str] = ("stick",),
        body_exempt: Iterable[str] = (),
        cell_inset_m: float = 0.0,
    ) -> None:
        self.grid = grid
        self._stick_parts = frozenset(stick_parts)
        self._body_exempt = frozenset(body_exempt)
        lo = np.asarray(body_min_m, dtype=float)
        hi = np.asarray(body_max_m, dtype=float)
        self._body_center = (lo + hi) / 2.0
        self._body_lo = tuple(float(v) for v in lo)
        self._body_hi = tuple(float(v) for v in hi)
        body = fcl.CollisionObject(fcl.Box(*(hi - lo)), fcl.Transform(self._body_center))
        self._body_manager = fcl.DynamicAABBTreeCollisionManager()
        self._body_manager.registerObjects([body])
        self._body_manager.setup()
        self._cell_objects: dict[Index, fcl.CollisionObject] = {}
        side = grid.cell_size_m - 2.0 * cell_inset_m if grid is not None else 0.0
        self._cell_side_m = side
        for idx in grid.indices() if grid is not None else ():
            c = np.asarray(grid.center_m(idx))  # type: ignore[union-attr]
            self._cell_objects[idx] = fcl.CollisionObject(
                fcl.Box(side, side, side), fcl.Transform(c)
            )
        self._blocked: set[Index] = set(self._cell_objects)
        # The same set as a (W, H, D) mask, for the bounding-box pre-filter.
        self._mask = np.ones(grid.shape if grid is not None else (0, 0, 0), dtype=bool)
        self._cells_manager = fcl.DynamicAABBTreeCollisionManager()
        self._cells_manager.registerObjects(list(self._cell_objects.values()))
        self._cells_manager.setup()
        self._capsule_geoms: dict[tuple[str, float, float], fcl.CollisionObject] = {}
        self._request = fcl.CollisionRequest()
        # Capsules known clear (hapex/core/collision_memo.py), and which capsules are the
        # stick's; the grid's box, every cell box inside it.
        self._memo = ClearMemo()
        self.answers = AnswerMemo()  # whole checks' answers (hapex/core/answer_memo.py)
        self._stick_of: dict[tuple[str, int, float], bool] = {}
        if grid is not None:
            origin = np.asarray(grid.origin_m, dtype=float)
            sw, sh, sd = grid.shape
            self._grid_lo = origin
            self._grid_hi = origin + np.array([sd, sw, sh], dtype=float) * grid.cell_size_m

    # -- obstacles ------------------------------------------------------------------------
    @property
    def obstacle_cells(self) -> frozenset[Index]:
        return frozenset(self._blocked)

    def set_free(self, index: Index) -> None:
        """The cell is known free: remove its obstacle box."""
        if index in self._blocked:
            self._blocked.remove(index)
            self._mask[index] = False
            self.answers.freed()
            self._cells_manager.unregisterObject(self._cell_objects[index])
            self._cells_manager.update()

    def set_obstacle(self, index: Index) -> None:
        """The cell is not known free (again): add its obstacle box."""
        if index not in self._blocked:
            self._blocked.add(index)
            self._mask[index] = True
            self._memo.clear()
            self.answers.blocked()
            self._cells_manager.registerObject(self._cell_objects[index])
            self._cells_manager.update()

    def sync_free(self, free_cells: Iterable[Index]) -> None:
        """Make exactly ``free_cells`` free; every other cell an obstacle."""
        free = set(free_cells)
        for idx in list(self._blocked & free):
            self.set_free(idx)
        for idx in set(self._cell_objects) - free - self._blocked:
            self.set_obstacle(idx)

    # -- queries --------------------------------------------------------------------------
    def _capsule_object(self, cap: CapsuleLike | _Piece) -> fcl.CollisionObject:
        a = np.asarray(cap.a_m, dtype=float)
        b = np.asarray(cap.b_m, dtype=float)
        axis = b - a
        length = math.sqrt(float(axis[0]) ** 2 + float(axis[1]) ** 2 + float(axis[2]) ** 2)
        key = (cap.name, round(length, 6), float(cap.radius_m))
        obj = self._capsule_geoms.get(key)
        rot = _rotation_z_to(axis / length) if length > 1e-9 else np.eye(3)
        tf = fcl.Transform(rot, (a + b) / 2.0)
        if obj is None:
            geom = (
                fcl.Capsule(float(cap.radius_m), length)
                if length > 1e-9
                else fcl.Sphere(float(cap.radius_m))
            )
            obj = fcl.CollisionObject(geom, tf)
            self._capsule_geoms[key] = obj
        else:
            obj.setTransform(tf)
        return obj

    def _pieces(self, cap: CapsuleLike, whole: fcl.CollisionObject) -> list[fcl.CollisionObject]:
        a = np.asarray(cap.a_m, dtype=float)
        b = np.asarray(cap.b_m, dtype=float)
        length = float(np.linalg.norm(b - a))
        step = self.grid.cell_size_m if self.grid is not None else length
        n = max(1, math.ceil(length / step - 1e-9))
        if n == 1:
            return [whole]
        out = []
        for k in range(n):
            pa, pb = a + (b - a) * (k / n), a + (b - a) * ((k + 1) / n)
            out.append(self._capsule_object(_Piece(f"{cap.name}#{k}", pa, pb, cap.radius_m)))
        return out

    def _clearance(
        self,
        a_m: np.ndarray,
        b_m: np.ndarray,
        rng: tuple[int, ...] | None,
        shut: Collection[Index],
        radius_m: float,
    ) -> float:
        """The distance screen's lower bound on the segment's distance to the obstacle cells
        of ``rng`` but ``shut``: with points SCREEN_STEP_M apart, and where that does not
        clear the radius (those cells only), SCREEN_FINE_STEP_M apart."""
        grid, mask, side = self.grid, self._mask, self._cell_side_m
        assert grid is not None
        limit = radius_m + SCREEN_MARGIN_M
        return cell_clearance_m(
            a_m, b_m, rng, mask, grid, side, shut, refine=(limit, SCREEN_FINE_STEP_M)
        )

    def _cell_of(self, translation: np.ndarray) -> Index | None:
        if self.grid is None:
            return None
        return self.grid.index_of(
            (float(translation[0]), float(translation[1]), float(translation[2]))
        )

    def check(
        self, capsules: Iterable[CapsuleLike], open_cell: Index | None = None
    ) -> CollisionReport:
        """Every capsule against the body and the obstacle cells.

        Stick capsules may enter ``open_cell``; nothing else may.
        """
        return self.check_open(capsules, frozenset() if open_cell is None else {open_cell})

    def check_open(
        self, capsules: Iterable[CapsuleLike], open_cells: Collection[Index] = ()
    ) -> CollisionReport:
        """As :meth:`check`, with several cells open to the stick (a blended probe)."""
        hits: list[Hit] = []
        found: list[Index] = []
        body_hits: list[bool] = []

        # The manager reports broad-phase (AABB) pairs; the narrow phase is ours. Each pair
        # holds the capsule and one cell box; the cell is the object that is not the capsule
        # (python-fcl hands over new wrappers, so compare translations). Cells open to this
        # capsule, or already found, skip the narrow phase.
        skip: set[Index] = set()
        cap_t: list[float] = [0.0, 0.0, 0.0]

        def on_cell(o1: fcl.CollisionObject, o2: fcl.CollisionObject, _d: object) -> bool:
            t = o1.getTranslation()
            if t[0] == cap_t[0] and t[1] == cap_t[1] and t[2] == cap_t[2]:
                t = o2.getTranslation()
            idx = self._cell_of(t)
            if idx is None or idx in skip:
                return False
            if fcl.collide(o1, o2, self._request, fcl.CollisionResult()) == 0:
                return False
            found.append(idx)
            skip.add(idx)
            return False

        def on_body(o1: fcl.CollisionObject, o2: fcl.CollisionObject, _d: object) -> bool:
            if fcl.collide(o1, o2, self._request, fcl.CollisionResult()) == 0:
                return False
            body_hits.append(True)
            return True

        caps = list(capsules)
        if not caps:
            return CollisionReport(())
        # Capsules the memo clears (clear before, and not moved by their margin since) have no
        # contact; the others go through the screen and fcl.
        memo = self._memo
        stick_of = self._stick_of
        opened: frozenset[Index] | None = None
        todo: list[int] = []
        keys: list[tuple[str, int, float]] = []
        ends: list[tuple[list[float], list[float], bool]] = []
        ndarray = np.ndarray
        for i, cap in enumerate(caps):
            key = (cap.name, id(cap.part), cap.radius_m)  # (an enum member is a singleton)
            stick = stick_of.get(key)
            if stick is None:
                stick = stick_of[key] = _part_name(cap) in self._stick_parts
            a_m, b_m = cap.a_m, cap.b_m
            a = a_m.tolist() if type(a_m) is ndarray else [float(v) for v in a_m]
            b = b_m.tolist() if type(b_m) is ndarray else [float(v) for v in b_m]
            if stick and opened is None:
                opened = frozenset(open_cells)
            if not memo.clears(key, a, b, opened if stick else None):
                todo.append(i)
                keys.append(key)
                ends.append((a, b, stick))
        if not todo:
            return CollisionReport(())
        caps = [caps[i] for i in todo]
        # Every capsule's bounding box at once; fcl only for capsules near an obstacle cell
        # (and not cleared by the distance screen) or near the body.
        a_all = np.array([e[0] for e in ends], dtype=float)
        b_all = np.array([e[1] for e in ends], dtype=float)
        r_all = np.array([float(k[2]) for k in keys])
        lo, hi = bounding_boxes(a_all, b_all, r_all)
        blo, bhi = np.asarray(self._body_lo), np.asarray(self._body_hi)
        # Each box's gap to the body box (> 0: apart along some axis) and to the grid's box.
        body_gap: list[float] = np.maximum(blo - hi, lo - bhi).max(axis=1).tolist()
        grid = self.grid
        use_cells = grid is not None and bool(self._cell_objects)
        ranges = cell_ranges(lo, hi, grid) if use_cells else None  # type: ignore[arg-type]
        if use_cells:
            glo, ghi = self._grid_lo, self._grid_hi
            grid_gap: list[float] = np.maximum(glo - hi, lo - ghi).max(axis=1).tolist()
            grown = cell_ranges(lo - MEMO_REACH_M, hi + MEMO_REACH_M, grid)  # type: ignore[arg-type]
        for i, cap in enumerate(caps):
            stick = ends[i][2]
            cell_margin = math.inf
            if ranges is None:
                near_cells = False
            elif ranges[i] is None:
                near_cells = False
                cell_margin = grid_gap[i] - SCREEN_MARGIN_M
            else:
                radius = float(r_all[i])
                shut = open_cells if stick else ()
                # Clear of the grown range (so of the screen's own, smaller one): the cells
                # beyond it are MEMO_REACH_M further away than the screen's margin.
                bound = self._clearance(a_all[i], b_all[i], grown[i], shut, radius)
                near_cells = not bound > radius + SCREEN_MARGIN_M
                cell_margin = min(bound - radius - SCREEN_MARGIN_M, MEMO_REACH_M)
            exempt = cap.name in self._body_exempt
            near_body = body_gap[i] <= 0.0 and not exempt
            if not (near_cells or near_body):
                body_margin = math.inf if exempt else body_gap[i]
                memo.remember(
                    keys[i], ends[i][0], ends[i][1], min(cell_margin, body_margin),
                    opened if stick else None,
                )  # fmt: skip
                continue
            obj = self._capsule_object(cap)
            if near_cells:
                found.clear()
                skip.clear()
                if stick:
                    skip.update(open_cells)
                # A long capsule's bounding box spans many cells it does not touch, and every
                # one is a broad-phase pair to narrow down; pieces about a cell long, with the
                # same radius, cover exactly the same volume with far fewer pairs.
                for piece in self._pieces(cap, obj):
                    t = piece.getTranslation()
                    cap_t[0], cap_t[1], cap_t[2] = float(t[0]), float(t[1]), float(t[2])
                    self._cells_manager.collide(
                        piece, fcl.CollisionData(request=self._request), on_cell
                    )
                hits.extend(Hit(cap.name, idx) for idx in found)
            if near_body:
                body_hits.clear()
                self._body_manager.collide(obj, fcl.CollisionData(request=self._request), on_body)
                if body_hits:
                    hits.append(Hit(cap.name, BODY))
        return CollisionReport(tuple(hits))


@dataclass(frozen=True)
class _Piece:
    """A length of a capsule (same radius), for the broad phase."""

    name: str
    a_m: np.ndarray
    b_m: np.ndarray
    radius_m: float
    part: Enum | None = None


def _part_name(cap: CapsuleLike) -> str:
    part = cap.part
    value = getattr(part, "value", part)
    return str(value).lower()
