"""The exploration map: states, reasons, refusals, enclosed cells."""

import copy

import pytest

from hapex.core.grid import CellState, GridSpec
from hapex.core.map import Classification, ExplorationMap, MapConflict, Reason


def layer(w: int, h: int, d: int = 1) -> GridSpec:
    return GridSpec((w, h, d), 0.1, (0.5, -w * 0.05, 0.1))


def test_a_new_map_is_all_unknown_with_counts_per_state():
    m = ExplorationMap(layer(3, 2, 2))
    assert m.counts()[CellState.UNKNOWN] == 12
    assert sum(m.counts().values()) == 12
    assert set(m.counts()) == set(CellState)
    assert not m.is_complete
    assert list(m.layer(1))[:2] == [(0, 0, 1), (1, 0, 1)]
    assert len(list(m.layer(1))) == 6


def test_classify_records_state_reason_counts_and_history():
    m = ExplorationMap(layer(3, 3))
    assert m.classify((0, 0, 0), CellState.FREE) == Classification((0, 0, 0), CellState.FREE)
    m.classify((1, 0, 0), CellState.OCCUPIED)
    m.classify((2, 2, 0), CellState.OUT_OF_REACH, Reason.NO_IK)
    assert m.state((1, 0, 0)) is CellState.OCCUPIED
    assert m.reason((2, 2, 0)) is Reason.NO_IK and m.reason((0, 0, 0)) is None
    c = m.counts()
    assert (c[CellState.FREE], c[CellState.OCCUPIED], c[CellState.OUT_OF_REACH]) == (1, 1, 1)
    assert c[CellState.UNKNOWN] == 6
    assert [h.index for h in m.history()] == [(0, 0, 0), (1, 0, 0), (2, 2, 0)]
    assert list(m.cells(CellState.FREE)) == [(0, 0, 0)]
    assert "arm" in Reason.NO_IK.description


def test_reclassifying_with_the_same_state_is_a_no_op():
    m = ExplorationMap(layer(2, 2))
    m.classify((0, 0, 0), CellState.BLOCKED, Reason.ENCLOSED)
    assert m.classify((0, 0, 0), CellState.BLOCKED, Reason.ENCLOSED) is None
    assert m.counts()[CellState.BLOCKED] == 1
    assert len(m.history()) == 1


@pytest.mark.parametrize(
    "first, second",
    [
        ((CellState.FREE, None), (CellState.OCCUPIED, None)),
        ((CellState.OCCUPIED, None), (CellState.FREE, None)),
        ((CellState.OUT_OF_REACH, Reason.NO_IK), (CellState.FREE, None)),
        ((CellState.BLOCKED, Reason.ENCLOSED), (CellState.BLOCKED, Reason.NO_SAFE_APPROACH)),
    ],
)
def test_a_classified_cell_refuses_a_contradictory_state(first, second):
    m = ExplorationMap(layer(2, 2))
    m.classify((1, 1, 0), *first)
    with pytest.raises(MapConflict, match="already"):
        m.classify((1, 1, 0), *second)
    assert m.state((1, 1, 0)) is first[0]


@pytest.mark.parametrize(
    "state, reason",
    [
        (CellState.FREE, Reason.NO_IK),
        (CellState.OCCUPIED, Reason.ENCLOSED),
        (CellState.OUT_OF_REACH, None),
        (CellState.OUT_OF_REACH, Reason.ENCLOSED),
        (CellState.BLOCKED, None),
        (CellState.BLOCKED, Reason.ARM_COLLISION),
    ],
)
def test_every_not_reached_cell_needs_a_reason_that_fits(state, reason):
    m = ExplorationMap(layer(2, 2))
    with pytest.raises(MapConflict, match="does not fit"):
        m.classify((0, 0, 0), state, reason)
    assert m.is_unknown((0, 0, 0))


def test_unknown_is_not_a_classification_and_outside_cells_are_refused():
    m = ExplorationMap(layer(2, 2))
    with pytest.raises(ValueError):
        m.classify((0, 0, 0), CellState.UNKNOWN)
    with pytest.raises(IndexError):
        m.classify((2, 0, 0), CellState.FREE)
    with pytest.raises(IndexError):
        m.state((0, 0, 1))


def test_enclosed_cells_are_those_no_free_cell_can_lead_to():
    # 5x5 layer; a plus of occupied cells around (2, 2); the stick is in (0, 0).
    m = ExplorationMap(layer(5, 5))
    m.classify((0, 0, 0), CellState.FREE)
    for c in ((1, 2, 0), (3, 2, 0), (2, 1, 0), (2, 3, 0)):
        m.classify(c, CellState.OCCUPIED)
    assert m.enclosed_cells() == {(2, 2, 0)}
    # everything else is unknown but can still be approached: never reported blocked
    assert len(m.approachable_unknown()) == 25 - 1 - 4 - 1
    # a cell the caller knows it can enter from outside the grid is not enclosed
    assert m.enclosed_cells(entry=[(2, 2, 0)]) == set()
    changes = m.mark_enclosed()
    assert [c.index for c in changes] == [(2, 2, 0)]
    assert m.state((2, 2, 0)) is CellState.BLOCKED and m.reason((2, 2, 0)) is Reason.ENCLOSED


def test_out_of_reach_cells_wall_off_what_lies_behind_them():
    # 4x1 row: free | out of reach | unknown | unknown  -> the two unknown cells are enclosed
    m = ExplorationMap(layer(4, 1))
    m.classify((0, 0, 0), CellState.FREE)
    changes = m.mark_out_of_reach([(0, 0, 0), (2, 0, 0), (3, 0, 0)])
    assert [c.index for c in changes] == [(1, 0, 0)]
    assert m.reason((1, 0, 0)) is Reason.NO_IK
    assert m.enclosed_cells() == {(2, 0, 0), (3, 0, 0)}


def test_with_no_free_cell_and_no_entry_every_unknown_cell_is_enclosed():
    m = ExplorationMap(layer(2, 2))
    assert len(m.enclosed_cells()) == 4
    assert m.enclosed_cells(entry=[(0, 0, 0)]) == set()


def test_a_copy_is_independent():
    m = ExplorationMap(layer(2, 2))
    c = copy.deepcopy(m)
    c.classify((0, 0, 0), CellState.FREE)
    assert m.is_unknown((0, 0, 0)) and c.is_free((0, 0, 0))
