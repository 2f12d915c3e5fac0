"""Map exports: an OctoMap binary tree (``.bt``) and a PLY point cloud of the cell centres and
the contact points (the run folder's ``map.bt`` and ``map.ply``; :mod:`hapex.mapio` holds the
map and journal files)."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from hapex.core.grid import CellState
from hapex.core.map import ExplorationMap
from hapex.errors import ConfigError
from hapex.ui.palette import STATE_RGB

#: Colours of the PLY export, per state (RGB): the palette the recording and the map picture use.
STATE_COLOURS: dict[CellState, tuple[int, int, int]] = STATE_RGB
STATE_CODES: dict[CellState, int] = {s: i for i, s in enumerate(CellState)}


def export_octomap(cells: ExplorationMap, path: Path) -> int:
    """Write an OctoMap binary tree (``.bt``) at the cell resolution; return the leaves set.

    Occupied cells become occupied leaves, free cells free leaves; unknown, out-of-reach and
    blocked cells are left out (unknown to OctoMap). Occupancies are set to the clamping
    limits (maximum likelihood). OctoMap voxels are aligned on multiples of the resolution:
    when the grid origin is not, each cell is stored in the voxel holding its centre.
    """
    import numpy as np
    import octomap

    tree = octomap.OcTree(cells.grid.cell_size_m)
    count = 0
    for index, state, _ in cells.items():
        if state is CellState.OCCUPIED or state is CellState.FREE:
            tree.updateNode(np.array(cells.grid.center_m(index)), state is CellState.OCCUPIED)
            count += 1
    tree.toMaxLikelihood()
    tree.updateInnerOccupancy()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not tree.writeBinary(str(path).encode()):
        raise ConfigError(f"cannot write OctoMap file {path}")
    return count


def export_ply(
    cells: ExplorationMap, path: Path, contacts: Iterable[tuple[float, float, float]] = ()
) -> int:
    """Write a PLY point cloud: one vertex per classified cell centre; return the count.

    Vertex properties: ``x y z`` (float32, metres, base frame), ``w h d`` (int16 indices),
    ``state`` (uint8 code: the position in :class:`CellState`, see :data:`STATE_CODES`) and
    ``red green blue`` (uint8, :data:`STATE_COLOURS`). ``contacts`` (the stick tip at each
    contact, metres) go in a second element, ``contact`` (``x y z`` float32), when given.
    """
    import numpy as np
    from plyfile import PlyData, PlyElement

    rows = []
    for index, state, _ in cells.items():
        if state is CellState.UNKNOWN:
            continue
        x, y, z = cells.grid.center_m(index)
        r, g, b = STATE_COLOURS[state]
        rows.append((x, y, z, *index, STATE_CODES[state], r, g, b))
    dtype = [
        ("x", "f4"), ("y", "f4"), ("z", "f4"),
        ("w", "i2"), ("h", "i2"), ("d", "i2"),
        ("state", "u1"), ("red", "u1"), ("green", "u1"), ("blue", "u1"),
    ]  # fmt: skip
    vertices = np.array(rows, dtype=dtype)
    elements = [PlyElement.describe(vertices, "vertex")]
    tips = [tuple(float(v) for v in p) for p in contacts]
    if tips:
        pts = np.array(tips, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
        elements.append(PlyElement.describe(pts, "contact"))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    PlyData(elements, comments=[f"hapex map, states: {[s.value for s in CellState]}"]).write(
        str(path)
    )
    return len(rows)
