"""``neural``: the Luo and Yang shunting neural network (seed thesis sections 4.2.4 and 5.4).

One neuron per cell of the current vertical layer, connected to its 8 in-layer neighbours.
The activity ``x_i`` follows the shunting equation (thesis equation 4.1)::

    dx_i/dt = -A x_i + (B - x_i) ([I_i]+ + sum_j w_ij [x_j]+) - (D + x_i) [I_i]-

with ``[a]+ = max(a, 0)``, ``[a]- = max(-a, 0)`` and the external input ``I_i = E`` for an
unknown cell, ``0`` for a known-free cell and ``-E`` for a known obstacle (occupied, out of
reach or blocked). The weights are ``w_ij = mu / |i - j|`` (``|i - j|`` = 1 or sqrt 2 cells,
the in-layer distance), zero beyond the 8-neighbourhood. The activity stays in ``[-D, B]``.

Integration: explicit Euler with step ``dt_s``. The thesis does not give its values; the ones
here are Luo and Yang's (A = 50, B = D = 1, E = 100, mu = 0.7), with ``dt_s = 0.002`` so that
``dt_s * (A + E + 8 mu B)`` stays well below 1 (a stable, non-oscillating Euler step). When a
layer is entered the network is built and run for ``warmup_steps = 100`` steps (thesis 5.4);
then it advances ``steps_per_move`` steps before each decision, with the inputs of the current
map.

Decision (thesis 5.4, with Luo and Yang's turn term): among the in-layer face neighbours that
are not known obstacles, take the one maximising ``x_k + c * (1 - |dtheta_k| / pi)``, where
``dtheta_k`` is the change of heading the move needs (0 before the first move). If it is
unknown and more active than the current cell, probe it; otherwise (all neighbours less
active: explored or obstacles) go to the nearest unexplored cell of the layer through known-free
cells, the most active one among equally near cells. A layer with no approachable unknown cell
left is done and the next one starts.
"""

from __future__ import annotations

import math
from collections.abc import Set
from dataclasses import dataclass

import numpy as np

from hapex.core.grid import CellState, GridSpec, Index
from hapex.core.map import ExplorationMap
from hapex.core.planners.base import (
    Planner,
    Step,
    current_layer,
    layer_neighbours,
    nearest_targets,
    straighten,
)


@dataclass(frozen=True)
class ShuntingParams:
    """Parameters of equation 4.1 and of the decision rule (dimensionless unless named)."""

    a: float = 50.0  # passive decay rate, 1/s
    b: float = 1.0  # upper bound of the activity
    d: float = 1.0  # lower bound of the activity (as -D)
    e: float = 100.0  # magnitude of the external input
    mu: float = 0.7  # lateral weight at one cell distance
    dt_s: float = 0.002  # Euler step, s
    warmup_steps: int = 100
    steps_per_move: int = 1
    turn_weight: float = 0.01  # c: weight of (1 - |dtheta| / pi) beside the activity


class ShuntingNetwork:
    """The activity of one vertical layer (``W x H`` neurons), integrated with explicit Euler."""

    def __init__(self, width: int, height: int, params: ShuntingParams) -> None:
        self.p = params
        self.x = np.zeros((width, height))

    def step(self, inputs: np.ndarray, steps: int = 1) -> None:
        """Advance ``steps`` Euler steps with external input ``inputs`` (shape ``W x H``)."""
        p = self.p
        excite = np.maximum(inputs, 0.0)
        inhibit = np.maximum(-inputs, 0.0)
        diag = p.mu / math.sqrt(2.0)
        for _ in range(steps):
            xp = np.pad(np.maximum(self.x, 0.0), 1)
            faces = xp[2:, 1:-1] + xp[:-2, 1:-1] + xp[1:-1, 2:] + xp[1:-1, :-2]
            corners = xp[2:, 2:] + xp[:-2, :-2] + xp[2:, :-2] + xp[:-2, 2:]
            lateral = p.mu * faces + diag * corners
            dx = -p.a * self.x + (p.b - self.x) * (excite + lateral) - (p.d + self.x) * inhibit
            self.x = self.x + p.dt_s * dx


def _heading_change_rad(prev: tuple[int, int] | None, move: tuple[int, int]) -> float:
    if prev is None:
        return 0.0
    dot = prev[0] * move[0] + prev[1] * move[1]
    cross = prev[0] * move[1] - prev[1] * move[0]
    return abs(math.atan2(cross, dot))


class NeuralPlanner(Planner):
    name = "neural"
    uses_seed = False

    def __init__(self, grid: GridSpec, seed: int = 0, params: ShuntingParams | None = None):
        super().__init__(grid, seed)
        self.params = params or ShuntingParams()
        self.net: ShuntingNetwork | None = None
        self.net_layer: int | None = None
        self.heading: tuple[int, int] | None = None

    def inputs(self, cells: ExplorationMap, layer: int) -> np.ndarray:
        w_n, h_n, _ = self.grid.shape
        e = self.params.e
        out = np.zeros((w_n, h_n))
        for w, h, d in cells.layer(layer):
            s = cells.state((w, h, d))
            if s is CellState.UNKNOWN:
                out[w, h] = e
            elif s is not CellState.FREE:
                out[w, h] = -e
        return out

    def next_step(self, cells: ExplorationMap, current: Index, in_reach: Set[Index]) -> Step | None:
        layer = current_layer(cells, in_reach)
        if layer is None:
            return None
        inputs = self.inputs(cells, layer)
        if self.net is None or self.net_layer != layer:
            w_n, h_n, _ = self.grid.shape
            self.net = ShuntingNetwork(w_n, h_n, self.params)
            self.net.step(inputs, self.params.warmup_steps)
            self.net_layer = layer
            self.heading = None
        else:
            self.net.step(inputs, self.params.steps_per_move)
        x = self.net.x
        if current[2] == layer:
            best: tuple[float, Index] | None = None
            for n in sorted(layer_neighbours(self.grid, current)):
                s = cells.state(n)
                if s is not CellState.UNKNOWN and s is not CellState.FREE:
                    continue
                move = (n[0] - current[0], n[1] - current[1])
                turn = _heading_change_rad(self.heading, move)
                score = x[n[0], n[1]] + self.params.turn_weight * (1.0 - turn / math.pi)
                if best is None or score > best[0]:
                    best = (score, n)
            if (
                best is not None
                and cells.is_unknown(best[1])
                and best[1] in in_reach
                and x[best[1][0], best[1][1]] > x[current[0], current[1]]
            ):
                n = best[1]
                self.heading = (n[0] - current[0], n[1] - current[1])
                return Step(n, (current,))
        _, steps = nearest_targets(cells, current, in_reach, cells.layer(layer))
        steps.sort(key=lambda s: (-x[s.target[0], s.target[1]], s.target))
        step = steps[0]
        self.heading = (step.target[0] - step.launch[0], step.target[1] - step.launch[1])
        if self.heading == (0, 0):
            self.heading = None
        return straighten(cells, step)
