"""Map file round trip and validation, journal and resume after a kill, OctoMap and PLY."""

import json
import os
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from hapex import map_export, mapio
from hapex.core.grid import CellState, GridSpec
from hapex.core.map import Classification, ExplorationMap, Reason
from hapex.errors import ConfigError

GRID = GridSpec.placed((4, 3, 2), 0.1, first_layer_x_m=0.5, bottom_z_m=0.1)


def sample_map() -> ExplorationMap:
    m = ExplorationMap(GRID)
    m.classify((0, 0, 0), CellState.FREE)
    m.classify((1, 0, 0), CellState.FREE)
    m.classify((2, 0, 0), CellState.OCCUPIED)
    m.classify((3, 2, 1), CellState.OUT_OF_REACH, Reason.NO_IK)
    m.classify((3, 1, 1), CellState.OUT_OF_REACH, Reason.ARM_COLLISION)
    m.classify((0, 2, 1), CellState.BLOCKED, Reason.ENCLOSED)
    return m


def test_map_round_trip_keeps_every_state_and_reason(tmp_path):
    m = sample_map()
    path = tmp_path / "run" / mapio.MAP_FILE
    mapio.save_map(m, path)
    data = json.loads(path.read_text())
    assert data["format"] == "hapex-map" and data["version"] == 1
    assert data["grid"] == {"shape": [4, 3, 2], "cell_size_m": 0.1, "origin_m": [0.5, -0.2, 0.1]}
    assert len(data["cells"]) == GRID.cell_count
    first = data["cells"][0]
    assert first == {"index": [0, 0, 0], "center_m": [0.55, -0.15, 0.15], "state": "free"}
    blocked = [c for c in data["cells"] if c["state"] == "blocked"]
    assert blocked == [{"index": [0, 2, 1], "center_m": [0.65, -0.15, 0.35],
                        "state": "blocked", "reason": "enclosed"}]  # fmt: skip
    back = mapio.load_map(path)
    assert back.grid == GRID
    assert list(back.items()) == list(m.items())
    assert back.counts() == m.counts()
    assert not list(tmp_path.glob("run/*.tmp"))  # atomic write leaves no temporary


def _doc(**over):
    doc = mapio.map_to_dict(sample_map())
    doc.update(over)
    return doc


def _cell_doc(i, **over):
    doc = mapio.map_to_dict(sample_map())
    doc["cells"][i].update(over)
    return doc


@pytest.mark.parametrize(
    "content, message",
    [
        ("{not json", "not valid JSON"),
        (json.dumps([1, 2]), "expected a JSON object"),
        (json.dumps(_doc(format="octomap")), "not a hapex map"),
        (json.dumps(_doc(version=2)), "unsupported map version"),
        (
            json.dumps(_doc(grid={"shape": [4, 3], "cell_size_m": 0.1, "origin_m": [0, 0, 0]})),
            "list of 3",
        ),
        (
            json.dumps(_doc(grid={"shape": [4, 0, 2], "cell_size_m": 0.1, "origin_m": [0, 0, 0]})),
            "positive",
        ),
        (
            json.dumps(_doc(grid={"shape": [4, 3, 2], "cell_size_m": -1, "origin_m": [0, 0, 0]})),
            "positive",
        ),
        (json.dumps(_doc(cells={})), "'cells' must be a list"),
        (json.dumps(_cell_doc(0, index=[9, 0, 0])), "outside the grid"),
        (json.dumps(_cell_doc(0, state="solid")), "unknown state"),
        (json.dumps(_cell_doc(0, reason="tired")), "unknown reason"),
        (json.dumps(_cell_doc(0, center_m=[0.0, 0.0, 0.0])), "does not match"),
        (json.dumps(_cell_doc(0, state="blocked")), "does not fit"),
        (json.dumps(_cell_doc(1, index=[0, 0, 0], center_m=[0.55, -0.15, 0.15])), "listed twice"),
    ],
)
def test_a_corrupt_map_file_is_one_clear_config_error(tmp_path, content, message):
    path = tmp_path / "map.json"
    path.write_text(content)
    with pytest.raises(ConfigError, match=message) as e:
        mapio.load_map(path)
    assert "\n" not in str(e.value) and str(path) in str(e.value)


def test_missing_map_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        mapio.load_map(tmp_path / "nope.json")


def test_journal_replays_into_the_map_and_resume_adds_it_to_the_saved_map(tmp_path):
    m = sample_map()
    mapio.save_map(m, tmp_path / mapio.MAP_FILE)
    jpath = tmp_path / mapio.JOURNAL_FILE
    with mapio.Journal(jpath, GRID) as j:
        j.append(Classification((1, 0, 0), CellState.FREE))  # already in the map: no-op
        j.append(Classification((1, 1, 0), CellState.OCCUPIED))
        j.append(Classification((0, 1, 1), CellState.BLOCKED, Reason.NO_SAFE_APPROACH))
    grid, changes = mapio.read_journal(jpath, GRID)
    assert grid == GRID and len(changes) == 3
    back = mapio.resume_map(tmp_path, GRID)
    assert back.state((1, 1, 0)) is CellState.OCCUPIED
    assert back.reason((0, 1, 1)) is Reason.NO_SAFE_APPROACH
    assert back.state((2, 0, 0)) is CellState.OCCUPIED  # from the saved map
    assert GRID.cell_count - back.unknown_count == 8


def test_a_torn_last_line_is_ignored_and_cut_before_appending(tmp_path):
    jpath = tmp_path / mapio.JOURNAL_FILE
    with mapio.Journal(jpath, GRID) as j:
        j.append(Classification((0, 0, 0), CellState.FREE))
        j.append(Classification((1, 0, 0), CellState.OCCUPIED))
    with open(jpath, "ab") as f:
        f.write(b'{"index": [2, 0, 0], "sta')  # killed mid-write
    _, changes = mapio.read_journal(jpath, GRID)
    assert [c.index for c in changes] == [(0, 0, 0), (1, 0, 0)]
    with mapio.Journal(jpath, GRID) as j:
        j.append(Classification((2, 0, 0), CellState.FREE))
    _, changes = mapio.read_journal(jpath, GRID)
    assert [c.index for c in changes] == [(0, 0, 0), (1, 0, 0), (2, 0, 0)]
    assert jpath.read_bytes().endswith(b"\n")


def test_a_corrupt_line_inside_the_journal_is_refused(tmp_path):
    jpath = tmp_path / "j.jsonl"
    with mapio.Journal(jpath, GRID) as j:
        j.append(Classification((0, 0, 0), CellState.FREE))
        j.append(Classification((1, 0, 0), CellState.FREE))
    lines = jpath.read_bytes().split(b"\n")
    lines[1] = b"garbage"
    jpath.write_bytes(b"\n".join(lines))
    with pytest.raises(ConfigError, match="line 2 is corrupt"):
        mapio.read_journal(jpath, GRID)


def test_journal_for_another_grid_or_contradicting_the_map_is_refused(tmp_path):
    jpath = tmp_path / mapio.JOURNAL_FILE
    with mapio.Journal(jpath, GRID) as j:
        j.append(Classification((2, 0, 0), CellState.FREE))
    other = GridSpec.placed((5, 3, 2), 0.1, 0.5, 0.1)
    with pytest.raises(ConfigError, match="is for 4x3x2"):
        mapio.read_journal(jpath, other)
    with pytest.raises(ConfigError, match="is for 4x3x2"):
        mapio.Journal(jpath, other)
    mapio.save_map(sample_map(), tmp_path / mapio.MAP_FILE)  # (2,0,0) is occupied there
    with pytest.raises(ConfigError, match="already occupied"):
        mapio.resume_map(tmp_path, GRID)


_WRITER = textwrap.dedent(
    """
    import sys
    from hapex import mapio
    from hapex.core.grid import CellState, GridSpec
    from hapex.core.map import Classification
    grid = GridSpec.placed((10, 10, 6), 0.1, 0.5, 0.1)
    j = mapio.Journal(sys.argv[1], grid)
    for n, index in enumerate(grid.indices()):
        state = CellState.OCCUPIED if n % 7 == 3 else CellState.FREE
        j.append(Classification(index, state))
        print(*index, flush=True)  # acknowledged: on disk
    """
)


def test_resume_after_a_kill_loses_no_acknowledged_cell(tmp_path):
    jpath = tmp_path / mapio.JOURNAL_FILE
    proc = subprocess.Popen(
        [sys.executable, "-c", _WRITER, str(jpath)], stdout=subprocess.PIPE, text=True
    )
    acked = []
    assert proc.stdout is not None
    for line in proc.stdout:
        acked.append(tuple(int(v) for v in line.split()))
        if len(acked) == 40:
            os.kill(proc.pid, signal.SIGKILL)
            break
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    grid = GridSpec.placed((10, 10, 6), 0.1, 0.5, 0.1)
    cells = mapio.resume_map(tmp_path, grid)
    for index in acked:
        assert not cells.is_unknown(index)
    n_occupied = sum(1 for n in range(len(acked)) if n % 7 == 3)
    assert sum(1 for i in acked if cells.state(i) is CellState.OCCUPIED) == n_occupied
    # the journal can be continued where it stopped
    with mapio.Journal(jpath, grid) as j:
        j.append(Classification((9, 9, 5), CellState.FREE))
    assert mapio.resume_map(tmp_path, grid).is_free((9, 9, 5))


def test_octomap_export_reads_back_through_the_library(tmp_path):
    import octomap

    m = sample_map()
    path = tmp_path / "map.bt"
    assert map_export.export_octomap(m, path) == 3
    tree = octomap.OcTree(0.1)
    assert tree.readBinary(str(path).encode())
    assert tree.getResolution() == pytest.approx(0.1)
    for index, state, _ in m.items():
        node = tree.search(np.array(GRID.center_m(index)))
        if state is CellState.OCCUPIED:
            assert tree.isNodeOccupied(node) and node.getOccupancy() > 0.9
        elif state is CellState.FREE:
            assert not tree.isNodeOccupied(node) and node.getOccupancy() < 0.2
        else:
            with pytest.raises(octomap.NullPointerException):  # unknown to OctoMap
                node.getOccupancy()
    leaves = [(tuple(np.round(leaf.getCoordinate(), 3)), leaf.getSize())
              for leaf in tree.begin_leafs()]  # fmt: skip
    assert len(leaves) == 3 and all(size == pytest.approx(0.1) for _, size in leaves)


def test_ply_export_reads_back_through_plyfile(tmp_path):
    from plyfile import PlyData

    m = sample_map()
    path = tmp_path / "map.ply"
    assert map_export.export_ply(m, path) == 6
    ply = PlyData.read(str(path))
    v = ply["vertex"]
    assert len(v) == 6
    cols = zip(v["w"], v["h"], v["d"], strict=True)
    by_index = {(int(a), int(b), int(c)): i for i, (a, b, c) in enumerate(cols)}
    for index, state, _ in m.items():
        if state is CellState.UNKNOWN:
            assert index not in by_index
            continue
        i = by_index[index]
        assert (v["x"][i], v["y"][i], v["z"][i]) == pytest.approx(GRID.center_m(index), abs=1e-6)
        assert v["state"][i] == map_export.STATE_CODES[state]
        assert (v["red"][i], v["green"][i], v["blue"][i]) == map_export.STATE_COLOURS[state]


def test_a_kill_before_the_header_was_written_leaves_an_empty_journal(tmp_path):
    jpath = tmp_path / mapio.JOURNAL_FILE
    jpath.write_bytes(b'{"format": "hapex-jou')  # torn header
    assert mapio.read_journal(jpath, GRID) == (GRID, [])
    with pytest.raises(ConfigError, match="no header"):
        mapio.read_journal(jpath)
    assert mapio.resume_map(tmp_path, GRID).unknown_count == GRID.cell_count
    with mapio.Journal(jpath, GRID) as j:
        j.append(Classification((0, 0, 0), CellState.FREE))
    assert mapio.read_journal(jpath, GRID)[1] == [Classification((0, 0, 0), CellState.FREE)]
