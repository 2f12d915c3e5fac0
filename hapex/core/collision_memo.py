"""A memo of capsules the collision scene found clear, for its next checks
(hapex/core/collision.py).

When the scene clears a capsule (its distance screen, or its bounding box clear of the grid
and of the body), the capsule's clearance at that place is known to a margin: a lower bound
on how far its segment may move and still stay clear of every obstacle the scene had then.
A later check of the same capsule (name, part and radius) whose two ends each lie less than
that margin from where they were is clear again, without the screen and without fcl: every
point of its segment lies within that distance of the matching point of the old segment, and
the distance to a box is 1-Lipschitz. The memo holds while the scene only loses obstacles
(a cell made free); a new obstacle empties it. For the stick, the cells open to it are part
of what was cleared: an entry serves only the same open cells.
"""

from __future__ import annotations

from collections.abc import Hashable

# Entries kept per capsule (the control loop checks two configurations a step: where the
# next step goes, and where the arm would come to rest from there).
ENTRIES_PER_CAPSULE = 2
# Taken off every margin, for the rounding of the distances compared (far below fcl's own
# tolerance and the screen's margin).
MEMO_SLACK_M = 1e-9

_Entry = tuple[float, float, float, float, float, float, float, object]


class ClearMemo:
    """Per capsule, up to :data:`ENTRIES_PER_CAPSULE` places where it was clear, each with
    its margin."""

    def __init__(self) -> None:
        # key -> [(ax, ay, az, bx, by, bz, margin squared, open cells or None), ...]
        self._entries: dict[Hashable, list[_Entry]] = {}

    def clear(self) -> None:
        """An obstacle was added: nothing known clear stays so."""
        self._entries.clear()

    def clears(self, key: Hashable, a: list[float], b: list[float], opened: object) -> bool:
        """Whether the capsule ``key`` with ends ``a``, ``b`` is clear by an entry made for
        the same ``opened`` cells (None: a capsule that may enter no cell)."""
        entries = self._entries.get(key)
        if not entries:
            return False
        ax, ay, az = a
        bx, by, bz = b
        for e in entries:
            if e[7] is not opened and e[7] != opened:
                continue
            dx, dy, dz = ax - e[0], ay - e[1], az - e[2]
            if dx * dx + dy * dy + dz * dz >= e[6]:
                continue
            dx, dy, dz = bx - e[3], by - e[4], bz - e[5]
            if dx * dx + dy * dy + dz * dz >= e[6]:
                continue
            return True
        return False

    def remember(
        self, key: Hashable, a: list[float], b: list[float], margin_m: float, opened: object
    ) -> None:
        """The capsule ``key`` is clear at ends ``a``, ``b`` and stays so while each end moves
        less than ``margin_m``."""
        m = margin_m - MEMO_SLACK_M
        if not m > 0.0:
            return
        entries = self._entries.setdefault(key, [])
        entries.append((a[0], a[1], a[2], b[0], b[1], b[2], m * m, opened))
        if len(entries) > ENTRIES_PER_CAPSULE:
            del entries[0]
