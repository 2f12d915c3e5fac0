"""The main job: step the coverage planner and move the stick through the grid, cell by cell.

Motion over the grid (architecture.md):

- every cell's IK is precomputed and seeded from its neighbours (the reach table); cells with no
  solution are out of reach before the arm moves;
- a probe is one straight Jacobian move at probe speed from a free cell into a neighbouring
  unknown cell, the target cell open to the stick only; the line is checked (reach, joint
  continuity, singularity, collisions) before the arm moves, and again one control step ahead
  while it moves;
- while a probe runs, the planner is asked what it would do if the cell proves free: when the
  answer is the next cell straight on, the move is extended without stopping;
- on contact the arm stops at once, the cell is marked occupied and the arm retraces its line
  back to the cell it came from;
- a transit to a far cell follows the planner's path through known-free cells, merged into
  straight segments, at transit speed;
- a cell whose approach is refused (collision with unknown space, singularity) is deferred and
  retried when more is known; only when nothing else can be learned is it reported blocked,
  with its reason. No random sampling planner anywhere.

The modules, one concern each:

- ``status``: the live status, the result, the abort, which stops are recovered;
- ``bookkeeping``: the explorer's state, the map and scene, the latch, contacts, deferrals;
- ``retract``, ``transit``, ``probe``: the three kinds of move;
- ``entry``: entering the grid from the front and leaving it;
- ``above``: probes of top-row cells from above the grid;
- ``explorer``: the run loop and the final states.
"""

from hapex.runtime.explorer.explorer import Explorer
from hapex.runtime.explorer.status import (
    ExploreAborted,
    ExploreResult,
    ExplorerStatus,
    Observer,
)

__all__ = ["ExploreAborted", "Explorer", "ExploreResult", "ExplorerStatus", "Observer"]
