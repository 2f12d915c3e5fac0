"""The exploration map: what is known of every cell of a :class:`GridSpec`, and why.

Every cell holds a :class:`CellState`. A cell that was not reached (``out_of_reach`` or
``blocked``) also holds a :class:`Reason` saying why; ``free`` and ``occupied`` cells hold none
(they were reached: the stick entered them, or touched what fills them).

Rules the map enforces (it raises :class:`MapConflict` otherwise):

- a classification is final: a classified cell may be classified again only with the same
  state and reason (a no-op, so replaying a journal is idempotent); ``free`` never becomes
  ``occupied`` or the other way round by :meth:`~ExplorationMap.classify`;
- the one exception is a **correction** (:meth:`~ExplorationMap.correct`): a cell held free
  (a probe's stick swept its probe line without a touch) that the stick later touches
  something in becomes occupied, visibly: the change says what the cell was and why it
  changed, the map keeps it (:meth:`~ExplorationMap.corrections`), and replaying the
  superseded ``free`` afterwards is a no-op;
- the reason must fit the state (see :data:`REASONS_FOR`).

The map also holds the **contact candidates** (:class:`ContactCandidates`): a contact that is in
one of a few cells, not known which (a through probe's, :mod:`hapex.core.probe_through`). A set
is *open* while none of its cells is occupied and two or more are not free; once all but one of
its cells are free and that one is unknown, :meth:`~ExplorationMap.placed_candidates` names it
(the caller classifies it occupied and journals that); a set with an occupied cell explains
nothing more. A set is kept (and journaled, and saved with the map) as found, never dropped, so
a resumed run knows it.

*Blocked* is defined once, here (:meth:`ExplorationMap.enclosed_cells`): an unknown cell is
enclosed when no chain of face-neighbour steps leads to it from a known-free cell (or from an
``entry`` cell the caller knows can be approached from outside the grid) through cells that
are unknown and in reach. Such a cell is surrounded by occupied cells, out-of-reach cells and
the grid boundary, so the stick cannot get to it through free space. Cells that *could* still be
approached are never reported blocked.

Pure: no I/O (the journal and the file format live in :mod:`hapex.mapio`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from enum import Enum

from hapex.core.grid import CellState, GridSpec, Index
from hapex.errors import HapexError


class MapConflict(HapexError):
    """A classification contradicts what the map already holds (a sensing or logic fault)."""


class Reason(str, Enum):
    """Why a cell was not reached. The value is what the map file stores."""

    # out_of_reach
    NO_IK = "no_ik"
    ARM_COLLISION = "arm_collision"
    # blocked
    ENCLOSED = "enclosed"
    NO_SAFE_APPROACH = "no_safe_approach"

    @property
    def description(self) -> str:
        return _DESCRIPTIONS[self]


_DESCRIPTIONS = {
    Reason.NO_IK: "the arm cannot put the stick tip at the cell centre with the tool orientation",
    Reason.ARM_COLLISION: "every arm pose reaching the cell collides with the robot or known cells",
    Reason.ENCLOSED: "enclosed by occupied or out-of-reach cells: no approach through free space",
    Reason.NO_SAFE_APPROACH: "the motion layer found no collision-free approach from free space",
}

#: The reasons each state accepts; ``None`` means "no reason" (the cell was reached).
REASONS_FOR: dict[CellState, frozenset[Reason | None]] = {
    CellState.FREE: frozenset({None}),
    CellState.OCCUPIED: frozenset({None}),
    CellState.OUT_OF_REACH: frozenset({Reason.NO_IK, Reason.ARM_COLLISION}),
    CellState.BLOCKED: frozenset({Reason.ENCLOSED, Reason.NO_SAFE_APPROACH}),
}

#: States that stop the stick (a cell in one of them is never entered).
IMPASSABLE = frozenset({CellState.OCCUPIED, CellState.OUT_OF_REACH, CellState.BLOCKED})


@dataclass(frozen=True)
class Classification:
    """One learned fact: cell ``index`` is ``state`` (for ``reason`` when not reached).

    A correction (see :meth:`ExplorationMap.correct`) also says the state it replaces
    (``was``) and why (``why``)."""

    index: Index
    state: CellState
    reason: Reason | None = None
    was: CellState | None = None
    why: str = ""

    @property
    def is_correction(self) -> bool:
        return self.was is not None


@dataclass(frozen=True)
class ContactCandidates:
    """A contact in one of ``cells`` (at least one of them holds what the stick touched; which
    is not known), made by the probe of ``target``."""

    cells: frozenset[Index]
    target: Index


#: What a map records and a journal holds, one line each.
MapChange = Classification | ContactCandidates


class ExplorationMap:
    """State (and reason) per cell of ``grid``; every cell starts unknown."""

    def __init__(self, grid: GridSpec) -> None:
        self.grid = grid
        self._state: dict[Index, CellState] = dict.fromkeys(grid.indices(), CellState.UNKNOWN)
        self._reason: dict[Index, Reason] = {}
        self._counts: dict[CellState, int] = dict.fromkeys(CellState, 0)
        self._counts[CellState.UNKNOWN] = grid.cell_count
        self._order: list[Classification] = []
        self._corrected: dict[Index, Classification] = {}
        self._candidates: list[ContactCandidates] = []

    def copy(self) -> ExplorationMap:
        """An independent copy (the grid is shared; it is immutable)."""
        other = ExplorationMap.__new__(ExplorationMap)
        other.grid = self.grid
        other._state = dict(self._state)
        other._reason = dict(self._reason)
        other._counts = dict(self._counts)
        other._order = list(self._order)
        other._corrected = dict(self._corrected)
        other._candidates = list(self._candidates)
        return other

    # -- queries ---------------------------------------------------------------------------

    def _check(self, index: Index) -> None:
        if index not in self._state:
            raise IndexError(f"cell {index} is outside the grid {self.grid.format_shape()}")

    def state(self, index: Index) -> CellState:
        self._check(index)
        return self._state[index]

    def reason(self, index: Index) -> Reason | None:
        self._check(index)
        return self._reason.get(index)

    def is_free(self, index: Index) -> bool:
        return self._state.get(index) is CellState.FREE

    def is_unknown(self, index: Index) -> bool:
        return self._state.get(index) is CellState.UNKNOWN

    def counts(self) -> dict[CellState, int]:
        """Number of cells per state (every state present, zero included)."""
        return dict(self._counts)

    def counts_by_name(self) -> dict[str, int]:
        return {s.value: n for s, n in self._counts.items()}

    @property
    def unknown_count(self) -> int:
        return self._counts[CellState.UNKNOWN]

    @property
    def is_complete(self) -> bool:
        return self._counts[CellState.UNKNOWN] == 0

    def cells(self, state: CellState | None = None) -> Iterator[Index]:
        """Indices (depth-major order), all of them or those in ``state``."""
        for index, s in self._state.items():
            if state is None or s is state:
                yield index

    def items(self) -> Iterator[tuple[Index, CellState, Reason | None]]:
        """``(index, state, reason)`` for every cell, depth-major order."""
        for index, s in self._state.items():
            yield index, s, self._reason.get(index)

    def layer(self, d: int) -> Iterator[Index]:
        """The indices of vertical layer ``d`` (``d = 0`` is nearest the robot)."""
        w_n, h_n, _ = self.grid.shape
        for h in range(h_n):
            for w in range(w_n):
                yield (w, h, d)

    def history(self) -> tuple[Classification, ...]:
        """Every classification that changed the map, in the order it was made (a corrected
        cell appears twice: as first classified, then its correction)."""
        return tuple(self._order)

    def corrections(self) -> tuple[Classification, ...]:
        """The corrections (cells held free that proved occupied), in the order made."""
        return tuple(c for c in self._order if c.is_correction)

    def correction(self, index: Index) -> Classification | None:
        """The correction of ``index``, or None when it was never corrected."""
        return self._corrected.get(index)

    # -- contact candidates ----------------------------------------------------------------

    def candidates(self) -> tuple[ContactCandidates, ...]:
        """Every candidate set recorded, in order (open, placed or explained)."""
        return tuple(self._candidates)

    def _undecided(self, c: ContactCandidates) -> list[Index] | None:
        """The cells of ``c`` not free, or None when one is occupied (nothing to learn)."""
        if any(self._state[i] is CellState.OCCUPIED for i in c.cells):
            return None
        return sorted(i for i in c.cells if self._state[i] is not CellState.FREE)

    def open_candidates(self) -> tuple[ContactCandidates, ...]:
        """The sets still undecided: no cell occupied, two or more not free."""
        out = []
        for c in self._candidates:
            left = self._undecided(c)
            if left is not None and len(left) > 1:
                out.append(c)
        return tuple(out)

    def candidate_cells(self) -> frozenset[Index]:
        """The unknown cells of the open sets but each set's own target (no through probe
        crosses them: :mod:`hapex.core.probe_through`; a target is often free, the cell behind
        an obstacle in a crossed cell)."""
        return frozenset(
            i
            for c in self.open_candidates()
            for i in c.cells
            if i != c.target and self.is_unknown(i)
        )

    def placed_candidates(self) -> list[tuple[ContactCandidates, Index]]:
        """``(set, cell)`` for each set whose cells are all free but ``cell``, unknown: the
        contact is in it (its first set only, once per cell)."""
        out: list[tuple[ContactCandidates, Index]] = []
        for c in self._candidates:
            left = self._undecided(c)
            if (
                left is not None
                and len(left) == 1
                and self.is_unknown(left[0])
                and all(cell != left[0] for _c, cell in out)
            ):
                out.append((c, left[0]))
        return out

    def refuted_candidates(self) -> tuple[ContactCandidates, ...]:
        """Sets whose every cell was found free (the contact was in a 'free' cell: a sliver a
        probe's stick passed by; see :mod:`hapex.core.probe_through`)."""
        return tuple(c for c in self._candidates if self._undecided(c) == [])

    def add_candidates(self, c: ContactCandidates) -> ContactCandidates | None:
        """Record a candidate set; the change, or None when it is recorded already."""
        for i in (*c.cells, c.target):
            self._check(i)
        if not c.cells:
            raise MapConflict(f"contact candidates of {c.target}: no cell")
        if c in self._candidates:
            return None
        self._candidates.append(c)
        return c

    # -- updates ---------------------------------------------------------------------------

    def classify(
        self, index: Index, state: CellState, reason: Reason | None = None
    ) -> Classification | None:
        """Record that ``index`` is ``state``; return the change, or None when already known.

        Raises :class:`MapConflict` when the cell already holds a different classification or
        the reason does not fit the state, and :class:`ValueError` for ``UNKNOWN``.
        """
        self._check(index)
        if state is CellState.UNKNOWN:
            raise ValueError("a cell cannot be classified as unknown")
        if reason not in REASONS_FOR[state]:
            wanted = sorted(r.value if r else "none" for r in REASONS_FOR[state])
            got = reason.value if reason else "none"
            raise MapConflict(
                f"cell {index}: reason {got!r} does not fit state {state.value!r} "
                f"(expected {', '.join(wanted)})"
            )
        old = self._state[index]
        corrected = self._corrected.get(index)
        if corrected is not None and state is corrected.was and reason is None:
            return None  # what the correction superseded (a journal replayed over it)
        if old is not CellState.UNKNOWN:
            if old is state and self._reason.get(index) is reason:
                return None
            old_reason = self._reason.get(index)
            old_txt = old.value + (f" ({old_reason.value})" if old_reason else "")
            new_txt = state.value + (f" ({reason.value})" if reason else "")
            raise MapConflict(f"cell {index} is already {old_txt}; refusing to make it {new_txt}")
        self._state[index] = state
        if reason is not None:
            self._reason[index] = reason
        self._counts[CellState.UNKNOWN] -= 1
        self._counts[state] += 1
        change = Classification(index, state, reason)
        self._order.append(change)
        return change

    def correct(self, index: Index, why: str) -> Classification | None:
        """A cell held free proved occupied (the stick touched something in it after a probe
        had swept its probe line without a touch, see the module doc): make it occupied and
        keep the change, with ``why``. None when it is corrected already; raises
        :class:`MapConflict` for a cell that is not free (nothing to correct)."""
        self._check(index)
        done = self._corrected.get(index)
        if done is not None:
            return None
        old = self._state[index]
        if old is not CellState.FREE:
            raise MapConflict(
                f"cell {index} is {old.value}, not free: there is no free cell to correct"
            )
        self._state[index] = CellState.OCCUPIED
        self._counts[CellState.FREE] -= 1
        self._counts[CellState.OCCUPIED] += 1
        change = Classification(index, CellState.OCCUPIED, None, CellState.FREE, why)
        self._corrected[index] = change
        self._order.append(change)
        return change

    def apply(self, change: MapChange) -> MapChange | None:
        if isinstance(change, ContactCandidates):
            return self.add_candidates(change)
        if change.is_correction:
            if change.was is not CellState.FREE or change.state is not CellState.OCCUPIED:
                raise MapConflict(
                    f"cell {change.index}: only free -> occupied is a correction, not "
                    f"{change.was.value if change.was else 'none'} -> {change.state.value}"
                )
            if self._corrected.get(change.index) is not None:
                return None
            if self.is_unknown(change.index):
                # A map that never held the cell free (a journal's tail replayed alone).
                self.classify(change.index, CellState.FREE)
            return self.correct(change.index, change.why)
        return self.classify(change.index, change.state, change.reason)

    # -- reachability ----------------------------------------------------------------------

    def approachable_unknown(self, entry: Iterable[Index] = ()) -> set[Index]:
        """Unknown cells reachable from known-free space through unknown cells.

        The flood starts at every unknown face neighbour of a free cell, and at every unknown
        cell of ``entry`` (cells the caller knows can be entered from outside the grid), and
        spreads through unknown cells only (never through occupied, out-of-reach or blocked).
        """
        seeds: list[Index] = [i for i in entry if self.is_unknown(i)]
        for index in self.cells(CellState.FREE):
            seeds.extend(n for n in self.grid.neighbours6(index) if self.is_unknown(n))
        seen = set(seeds)
        queue = deque(seeds)
        while queue:
            cur = queue.popleft()
            for n in self.grid.neighbours6(cur):
                if n not in seen and self.is_unknown(n):
                    seen.add(n)
                    queue.append(n)
        return seen

    def enclosed_cells(self, entry: Iterable[Index] = ()) -> set[Index]:
        """Unknown cells that cannot be approached through free space (see module doc)."""
        reachable = self.approachable_unknown(entry)
        return {i for i in self.cells(CellState.UNKNOWN) if i not in reachable}

    def mark_enclosed(self, entry: Iterable[Index] = ()) -> list[Classification]:
        """Classify every enclosed unknown cell ``blocked`` (reason ``enclosed``)."""
        changes = []
        for index in sorted(self.enclosed_cells(entry), key=lambda i: (i[2], i[1], i[0])):
            change = self.classify(index, CellState.BLOCKED, Reason.ENCLOSED)
            if change is not None:
                changes.append(change)
        return changes

    def mark_out_of_reach(
        self, in_reach: Iterable[Index], reason: Reason = Reason.NO_IK
    ) -> list[Classification]:
        """Classify every unknown cell not in ``in_reach`` as ``out_of_reach``."""
        reach = set(in_reach)
        changes = []
        for index in list(self.cells(CellState.UNKNOWN)):
            if index not in reach:
                change = self.classify(index, CellState.OUT_OF_REACH, reason)
                if change is not None:
                    changes.append(change)
        return changes
