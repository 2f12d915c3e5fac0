"""Jerk-limited straight-line references for the stick tip (Ruckig).

A move goes along the line from where the tip is to a target. Ruckig's limits are per axis, so
each axis gets the path limit times its share of the direction; with phase synchronisation every
axis then moves in proportion and the reference stays on the line. A move can be extended
along the same line while it runs (:meth:`LineReference.retarget`): the reference keeps its
velocity and acceleration, so collinear segments blend with no stop in between.

The reference is sampled at a time ``tau_s`` that the caller advances, scaled down whenever the
controller had to slow the joints (the path is kept, only the timing stretches).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Synchronization, Trajectory

from hapex.errors import KinematicsError

_EPS = 1e-6
_MIN_SHARE = 0.05


@dataclass(frozen=True)
class PathLimits:
    speed_mps: float
    accel_mps2: float
    jerk_mps3: float


class LineReference:
    """A Ruckig trajectory from a start state to a target at rest (or passing at speed)."""

    def __init__(
        self,
        p_start: np.ndarray,
        p_target: np.ndarray,
        limits: PathLimits,
        v_start: np.ndarray | None = None,
        a_start: np.ndarray | None = None,
    ) -> None:
        self.limits = limits
        self._otg = Ruckig(3)
        self._traj = Trajectory(3)
        self._plan(
            np.asarray(p_start, float),
            np.zeros(3) if v_start is None else np.asarray(v_start, float),
            np.zeros(3) if a_start is None else np.asarray(a_start, float),
            np.asarray(p_target, float),
        )

    def _plan(self, p0: np.ndarray, v0: np.ndarray, a0: np.ndarray, p1: np.ndarray) -> None:
        delta = p1 - p0
        dist = float(np.linalg.norm(delta))
        u = delta / dist if dist > 1e-9 else np.zeros(3)
        if dist <= 1e-9 and float(np.linalg.norm(v0)) > 1e-9:
            u = v0 / float(np.linalg.norm(v0))
        self.start_m = p0
        self.target_m = p1
        self.direction = u
        # Per-axis share of the path limits, floored: an axis the line barely uses may still
        # carry some velocity from a previous segment, and must be able to shed it quickly.
        share = np.maximum(np.abs(u), _MIN_SHARE)
        inp = InputParameter(3)
        inp.current_position = p0.tolist()
        inp.current_velocity = v0.tolist()
        inp.current_acceleration = a0.tolist()
        inp.target_position = p1.tolist()
        inp.target_velocity = [0.0, 0.0, 0.0]
        inp.target_acceleration = [0.0, 0.0, 0.0]
        # Limits per axis, never below what the current state already uses on that axis.
        inp.max_velocity = np.maximum(self.limits.speed_mps * share, np.abs(v0) + _EPS).tolist()
        inp.max_acceleration = np.maximum(
            self.limits.accel_mps2 * share, np.abs(a0) + _EPS
        ).tolist()
        inp.max_jerk = (self.limits.jerk_mps3 * share).tolist()
        inp.synchronization = Synchronization.Phase
        result = self._otg.calculate(inp, self._traj)
        if result not in (Result.Working, Result.Finished):
            # Phase synchronisation is impossible from a state off the line; fall back to time
            # synchronisation (the controller's correction keeps the tip on the path).
            inp.synchronization = Synchronization.Time
            result = self._otg.calculate(inp, self._traj)
            if result not in (Result.Working, Result.Finished):
                raise KinematicsError(f"Ruckig could not plan the move: {result}")
        self.duration_s = float(self._traj.duration)

    def sample(self, tau_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity, acceleration of the reference at ``tau_s`` (clamped)."""
        t = min(max(tau_s, 0.0), self.duration_s)
        p, v, a = self._traj.at_time(t)
        return np.asarray(p), np.asarray(v), np.asarray(a)

    def retarget(self, tau_s: float, p_target: np.ndarray) -> None:
        """Continue from the state at ``tau_s`` to a new target (time restarts at zero)."""
        p, v, a = self.sample(tau_s)
        self._plan(p, v, a, np.asarray(p_target, float))
