"""Answers of checks against the collision scene as it is now, for the same question asked
again (hapex/core/collision.py keeps one; hapex/core/approach.py and hapex/core/passable.py
ask it).

A line check (:func:`hapex.core.approach.check_line`) and a reach-table pose's check against
every cell not known free (:func:`hapex.core.passable.passable_cells`) are pure functions of
their inputs, the arm model and the scene's obstacle cells. The explorer asks many of them
again with the scene unchanged: on a 10x10x6 run 4068 of 12301 line checks (the transit
shortcut's and the launch check's lines from the same resting joints) and 30209 of 91344
passable-cell checks (each inside-turn plan asks every direction's table again).

An answer is kept as long as it is sure to be the one the computation would give now. Most
stand while cells are only made free (:meth:`freed`): removing an obstacle box adds no hit to
any check, and the inverse kinematics along a line does not depend on the scene. So a line
that passes still passes with the same joints, a line refused for reach or a singularity is
refused at the same step (every step before it passed its collision check and still does), and
a pose clear of every cell not known free stays clear. A line refused by a collision, and a
pose that collides, hold only for the obstacle cells exactly as they were (a freed cell can
remove the hit). A cell that becomes an obstacle again (:meth:`blocked`) ends every answer.
Keys are exact: the joints and points by their bytes, every other argument by value, the model
by identity (the entry keeps the model, so no later object can take its id).
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any

# At most this many answers of each kind (a bound on memory only: when it is reached, that
# kind starts again empty).
MAX_ANSWERS = 20000


class AnswerMemo:
    """Answers for the scene's current obstacle cells, by exact question."""

    def __init__(self) -> None:
        # Answers for the obstacle cells exactly as they are; answers that stand while cells
        # are only made free.
        self._exact: dict[Hashable, tuple[Any, Any]] = {}
        self._lasting: dict[Hashable, tuple[Any, Any]] = {}
        self.served = 0  # answers given from the memo (for tests and studies)

    def freed(self) -> None:
        """A cell was made free: only the answers that stand while cells are freed remain."""
        self._exact.clear()

    def blocked(self) -> None:
        """A cell became an obstacle (again): no answer stands."""
        self._exact.clear()
        self._lasting.clear()

    def get(self, model: Any, key: Hashable) -> Any | None:
        """The answer stored for ``key`` with this very ``model``, or None."""
        k = (id(model), key)
        got = self._exact.get(k)
        if got is None:
            got = self._lasting.get(k)
        if got is None or got[0] is not model:
            return None
        self.served += 1
        return got[1]

    def put(self, model: Any, key: Hashable, answer: Any, lasting: bool) -> None:
        """Keep ``answer``; ``lasting``: it stands while cells are only made free."""
        store = self._lasting if lasting else self._exact
        if len(store) >= MAX_ANSWERS:
            store.clear()
        store[(id(model), key)] = (model, answer)

    def __len__(self) -> int:
        return len(self._exact) + len(self._lasting)
