"""The joints' state between encoder counts, on the loop's model of each actuator.

The encoders count 1.2 mrad on the large joints (about 1 mm at the stick tip), a reading is
some milliseconds old (half a firmware cycle on average, plus the arm's read-back age), and a
joint's velocity follows its setpoint through a lag (kinova JACO2: the large actuators slower
than the small ones). Predicting the joints with the velocity sent (as if the arm were an
integrator) puts the estimate ahead of the arm while it speeds up and behind it while it slows
down, by the lag times the change of speed.

:class:`JointEstimator` runs the loop's identified model of each actuator on the points
actually sent: the firmware's setpoint (taken up half a cycle after the step on average,
truncated at the firmware's acceleration limit), the joint's reached/commanded ratio (from the
velocity observer), a lag of one or two equal poles per joint, integration to an angle. It
keeps the model's angles of the last cycles, compares a reading with the model's angle at the
time the reading was taken (not now), and corrects the model by a fixed share of the
difference (a steady-state Kalman gain: the quantisation is the measurement noise, what the
model misses the process noise). The estimate is of the joints now, at the step's start.

Pure and synchronous: the motion loop calls :meth:`JointEstimator.estimate` with each reading
and :meth:`JointEstimator.commanded` with the two points each step sends.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

_DOF = 6


@dataclass(frozen=True)
class ActuatorModel:
    """What the loop knows of the arm's actuators (identified on the arm; the profile states
    it under ``[motion]``)."""

    # Per joint: the velocity lag's time constant (s) and its order (1 or 2 equal poles).
    lag_tau_s: tuple[float, ...] = (0.0,) * _DOF
    lag_order: tuple[int, ...] = (1,) * _DOF
    # Age of a reading on the model's time line (s): the delay between the model's angle and
    # the reading that shows it, as identified from a step response (the points sent, the
    # readings that follow).
    reading_age_s: float = 0.0
    # Share of the difference between reading and model taken per step: beyond half an
    # encoder count (where the reading contradicts the model) and within it.
    gain: float = 0.3
    inner_gain: float = 0.3
    # A reading this many encoder counts off the model on some joint: the arm did not do what
    # was sent (stopped by a latch, a fault): the estimate restarts from the reading.
    reset_counts: float = 4.0

    def __post_init__(self) -> None:
        if len(self.lag_tau_s) != _DOF or len(self.lag_order) != _DOF:
            raise ValueError("lag_tau_s and lag_order need 6 values each")
        if not all(math.isfinite(t) and 0.0 <= t <= 0.2 for t in self.lag_tau_s):
            raise ValueError("lag_tau_s: each 0..0.2 s")
        if any(o not in (1, 2) for o in self.lag_order):
            raise ValueError("lag_order: 1 or 2 per joint")
        if not (math.isfinite(self.reading_age_s) and 0.0 <= self.reading_age_s <= 0.1):
            raise ValueError("reading_age_s: 0..0.1 s")
        if not (0.0 < self.gain <= 1.0 and 0.0 <= self.inner_gain <= 1.0):
            raise ValueError("gain must be in (0, 1], inner_gain in [0, 1]")

    @property
    def lag_delay_s(self) -> np.ndarray:
        """Each joint's equivalent delay (order x time constant: the lag's mean delay)."""
        return np.asarray(self.lag_tau_s, float) * np.asarray(self.lag_order, float)


class JointEstimator:
    """Per-joint actuator model run on the points sent, corrected towards the readings.

    Time runs in half firmware cycles: a step (two cycles) is four sub-steps, whose setpoints
    are the previous step's last point (until the first point is taken up, half a cycle after
    the step on average), the step's first point for a cycle, then its second."""

    def __init__(
        self,
        model: ActuatorModel,
        period_s: float,
        cycle_s: float,
        accel_rad_s2: np.ndarray,
        counts_rad: np.ndarray,
    ) -> None:
        self.model = model
        self.h_s = 0.5 * cycle_s
        self.substeps = max(1, int(round(period_s / self.h_s)))
        tau = np.asarray(model.lag_tau_s, float)
        self._a = np.where(tau > 0.0, 1.0 - np.exp(-self.h_s / np.maximum(tau, 1e-12)), 1.0)
        self._two = np.asarray(model.lag_order) == 2
        self._dv = np.asarray(accel_rad_s2, float) * self.h_s
        self._a_l: list[float] = self._a.tolist()
        self._dv_l: list[float] = self._dv.tolist()
        self._two_l: list[bool] = self._two.tolist()
        self._counts = np.asarray(counts_rad, float)
        # The age of a reading at the step's start, in sub-steps back from now.
        self._age_sub = model.reading_age_s / self.h_s
        self._past: deque[np.ndarray] = deque(maxlen=int(self._age_sub) + 3)
        self.q: np.ndarray | None = None
        self._sp = np.zeros(_DOF)  # the firmware setpoint as modelled
        self._s1 = np.zeros(_DOF)  # lag stages (reached velocity, rad/s)
        self._s2 = np.zeros(_DOF)
        self._then = np.zeros(_DOF)  # the point the arm keeps until the next is taken up
        self.resets = 0
        # Sum of squared innovations in encoder counts, and their number (their mean square
        # is what an identification of the model's parameters minimises).
        self.innovation_sq_counts = 0.0
        self.innovations = 0

    @property
    def velocity_rad_s(self) -> np.ndarray:
        """The modelled joint velocities now."""
        return np.where(self._two, self._s2, self._s1)

    def restart(self, q_meas: np.ndarray) -> None:
        """A move from rest: the model at the reading, standing still."""
        q = np.asarray(q_meas, float).copy()
        self.q = q
        self._past.clear()
        self._past.extend([q.copy()] * (self._past.maxlen or 1))
        self._sp[:] = 0.0
        self._s1[:] = 0.0
        self._s2[:] = 0.0
        self._then[:] = 0.0

    def _at_reading(self) -> np.ndarray:
        """The model's angles when the reading was taken (linear between sub-steps)."""
        k = int(self._age_sub)
        f = self._age_sub - k
        newer = self._past[-1 - k]
        older = self._past[-2 - k]
        return np.asarray(newer + f * (older - newer))

    def estimate(self, q_meas: np.ndarray) -> np.ndarray:
        """Correct the model with a reading; return the joints' estimate now."""
        y = np.asarray(q_meas, float)
        if self.q is None:
            self.restart(y)
            return y.copy()
        innov = y - self._at_reading()
        self.innovation_sq_counts += float(np.sum((innov / self._counts) ** 2))
        self.innovations += innov.size
        if float(np.max(np.abs(innov) / self._counts)) > self.model.reset_counts:
            # The arm did not do what the model says: start again from the reading, keeping
            # the motion the model has since.
            self.resets += 1
            shift = innov
        else:
            # Within half a count the reading (rounded to a count) agrees with the model; what
            # lies beyond is taken at ``gain``, what lies within at ``inner_gain``.
            half = 0.5 * self._counts
            inner = np.clip(innov, -half, half)
            shift = self.model.gain * (innov - inner) + self.model.inner_gain * inner
        self.q = self.q + shift
        for i in range(len(self._past)):
            self._past[i] = self._past[i] + shift
        return self.q.copy()

    def commanded(self, first: np.ndarray, then: np.ndarray, ratio: np.ndarray) -> None:
        """Advance the model over the step with its two points (as sent, gain included);
        ``ratio``: each joint's reached/commanded velocity as the observer has it."""
        if self.q is None:
            return
        t = np.asarray(then, float)
        f_l = np.asarray(first, float).tolist()
        t_l = t.tolist()
        r = np.asarray(ratio, float).tolist()
        half = self.substeps // 2
        seq = [self._then.tolist()] + [f_l] * half + [t_l] * (self.substeps - 1 - half)
        # Per joint in plain floats: the same operations as on the arrays (np.clip is
        # min(max(x, lo), hi) for numbers; np.where evaluates both and picks), the same numbers.
        sp, s1, s2 = self._sp.tolist(), self._s1.tolist(), self._s2.tolist()
        q = self.q.tolist()
        a_l, dv_l, two_l = self._a_l, self._dv_l, self._two_l
        h = self.h_s
        past = self._past
        array = np.array
        for cmd in seq:
            for j in range(_DOF):
                dv = dv_l[j]
                spj = sp[j] + min(max(cmd[j] - sp[j], -dv), dv)
                sp[j] = spj
                two = two_l[j]
                v_old = s2[j] if two else s1[j]
                aj = a_l[j]
                s1j = s1[j] + aj * (r[j] * spj - s1[j])
                s1[j] = s1j
                s2[j] = s2[j] + aj * (s1j - s2[j]) if two else s1j
                v_new = s2[j] if two else s1j
                q[j] = q[j] + 0.5 * (v_old + v_new) * h
            past.append(array(q))
        self._sp, self._s1, self._s2 = array(sp), array(s1), array(s2)
        self.q = array(q)
        self._then = t.copy()
