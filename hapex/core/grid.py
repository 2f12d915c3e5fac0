"""The exploration grid: shape, placement, cell indices and cell states.

Index convention (written down once, used everywhere): a cell index is ``(w, h, d)``:
``w`` counts along +y (width, centred on the arm), ``h`` along +z (height, from the bottom
layer), ``d`` along +x (depth, away from the robot). All positions are in the arm base frame
(x forward, y left, z up), in metres. ``origin_m`` is the grid corner with the smallest x, y, z.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass
from enum import Enum
from functools import lru_cache

from hapex.errors import GridSpecError

Index = tuple[int, int, int]

_GRID_RE = re.compile(r"^\s*(\d+)\s*[xX]\s*(\d+)\s*[xX]\s*(\d+)\s*$")
MAX_CELLS_PER_AXIS = 100


class CellState(str, Enum):
    """What is known of a cell. Every not-reached cell also carries a reason."""

    UNKNOWN = "unknown"
    FREE = "free"
    OCCUPIED = "occupied"
    OUT_OF_REACH = "out_of_reach"
    BLOCKED = "blocked"

    @property
    def is_classified(self) -> bool:
        return self is not CellState.UNKNOWN


def parse_grid(text: str) -> tuple[int, int, int]:
    """Parse ``WxHxD`` (e.g. ``10x10x6``) into ``(W, H, D)``; raise :class:`GridSpecError`."""
    m = _GRID_RE.match(text)
    if not m:
        raise GridSpecError(
            f"bad grid {text!r}: expected WIDTHxHEIGHTxDEPTH in cells, for example 10x10x6"
        )
    shape = (int(m.group(1)), int(m.group(2)), int(m.group(3)))
    if min(shape) < 1:
        raise GridSpecError(f"bad grid {text!r}: every dimension must be at least 1 cell")
    if max(shape) > MAX_CELLS_PER_AXIS:
        raise GridSpecError(f"bad grid {text!r}: at most {MAX_CELLS_PER_AXIS} cells along any axis")
    return shape


@dataclass(frozen=True)
class GridSpec:
    """Shape ``(W, H, D)`` in cells, cube side ``cell_size_m``, corner ``origin_m``."""

    shape: tuple[int, int, int]
    cell_size_m: float
    origin_m: tuple[float, float, float]

    @classmethod
    def placed(
        cls,
        shape: tuple[int, int, int],
        cell_size_m: float,
        first_layer_x_m: float,
        bottom_z_m: float,
        center_y_m: float = 0.0,
    ) -> GridSpec:
        """A grid whose nearest face is at ``first_layer_x_m``, bottom face at ``bottom_z_m``,
        centred on ``center_y_m`` across its width."""
        w = shape[0]
        return cls(
            shape=shape,
            cell_size_m=cell_size_m,
            origin_m=(first_layer_x_m, center_y_m - w * cell_size_m / 2.0, bottom_z_m),
        )

    @property
    def cell_count(self) -> int:
        w, h, d = self.shape
        return w * h * d

    def contains(self, index: Index) -> bool:
        w, h, d = index
        sw, sh, sd = self.shape
        return 0 <= w < sw and 0 <= h < sh and 0 <= d < sd

    def center_m(self, index: Index) -> tuple[float, float, float]:
        """Centre of cell ``(w, h, d)`` in the arm base frame."""
        w, h, d = index
        s = self.cell_size_m
        ox, oy, oz = self.origin_m
        return (ox + (d + 0.5) * s, oy + (w + 0.5) * s, oz + (h + 0.5) * s)

    def index_of(self, p_m: tuple[float, float, float]) -> Index | None:
        """The cell containing point ``p_m`` (base frame), or None outside the grid."""
        s = self.cell_size_m
        ox, oy, oz = self.origin_m
        x, y, z = p_m
        idx = (int((y - oy) // s), int((z - oz) // s), int((x - ox) // s))
        return idx if self.contains(idx) else None

    def indices(self) -> Iterator[Index]:
        """Every index, depth-major (nearest layer first), then height, then width."""
        w_n, h_n, d_n = self.shape
        for d in range(d_n):
            for h in range(h_n):
                for w in range(w_n):
                    yield (w, h, d)

    def neighbours6(self, index: Index) -> Iterator[Index]:
        """The face neighbours of a cell that lie inside the grid."""
        w, h, d = index
        sw, sh, sd = self.shape
        if w + 1 < sw:
            yield (w + 1, h, d)
        if w > 0:
            yield (w - 1, h, d)
        if h + 1 < sh:
            yield (w, h + 1, d)
        if h > 0:
            yield (w, h - 1, d)
        if d + 1 < sd:
            yield (w, h, d + 1)
        if d > 0:
            yield (w, h, d - 1)

    def neighbour_table(self) -> dict[Index, tuple[Index, ...]]:
        """Every cell's :meth:`neighbours6`, in that order, made once per grid shape (for the
        breadth-first searches of the planners; a shared table: not to be changed)."""
        return _neighbour_table(self.shape)

    def cell_bounds_m(
        self, index: Index
    ) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """``(min_m, max_m)`` corners of a cell."""
        c = self.center_m(index)
        h = self.cell_size_m / 2.0
        return (c[0] - h, c[1] - h, c[2] - h), (c[0] + h, c[1] + h, c[2] + h)

    def format_shape(self) -> str:
        return "x".join(str(n) for n in self.shape)


@lru_cache(maxsize=8)
def _neighbour_table(shape: tuple[int, int, int]) -> dict[Index, tuple[Index, ...]]:
    g = GridSpec(shape, 1.0, (0.0, 0.0, 0.0))
    return {i: tuple(g.neighbours6(i)) for i in g.indices()}
