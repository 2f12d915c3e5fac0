"""Answers of checks against the collision scene as it is now, for the same question asked
again (hapex/core/collision.py keeps one; hapex/core/approach.py and hapex/core/passable.py
ask it).

A line check (:func:`hapex.core.approach.check_line`) and a reach-table pose's check against
every cell not known free (:func:`hapex.core.passable.passable_cells`) are pure functions of
their inputs, the arm model and the scene's obstacle cells. The explorer asks many of them
again with the scene unchanged: on a 10x10x6 run 4068 of 12301 line checks (the transit
shortcut's and the launch check's lines from the same resting joints) and 30209 of 91344
passable-cell checks (each inside-turn plan asks every direction's table again). The memo holds
an answer only while the scene's obstacle cells stay as they were when it was computed: any
change (a cell made free or an obstacle again) empties it, so an answer served is the one the
computation gives now. Keys are exact: the joints and points by their bytes, every other
argument by value, the model by identity (the entry keeps the model, so no later object can
take its id).
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any

# At most this many answers between two changes of the scene (a bound on memory only: when it
# is reached the memo starts again empty).
MAX_ANSWERS = 20000


class AnswerMemo:
    """Answers for the scene's current obstacle cells, by exact question."""

    def __init__(self) -> None:
        self._answers: dict[Hashable, tuple[Any, Any]] = {}
        self.served = 0  # answers given from the memo (for tests and studies)

    def clear(self) -> None:
        """The scene's obstacle cells changed: no answer stands."""
        self._answers.clear()

    def get(self, model: Any, key: Hashable) -> Any | None:
        """The answer stored for ``key`` with this very ``model``, or None."""
        got = self._answers.get((id(model), key))
        if got is None or got[0] is not model:
            return None
        self.served += 1
        return got[1]

    def put(self, model: Any, key: Hashable, answer: Any) -> None:
        if len(self._answers) >= MAX_ANSWERS:
            self._answers.clear()
        self._answers[(id(model), key)] = (model, answer)

    def __len__(self) -> int:
        return len(self._answers)
