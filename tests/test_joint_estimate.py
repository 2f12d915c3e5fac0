"""The joint estimate on the actuator model (hapex.core.joint_estimate), against the calibrated
mock arm's true encoder angles: it follows a lagging joint between encoder counts better than
predicting with the velocity sent, and it starts again from the reading when the arm did not do
what was sent. Pure: the mock arm's firmware cycles are run by hand, no rig, no clock."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.kinova.arm import JACO2_LIMITS
from drivers.kinova.dynamics import CALIBRATED
from drivers.kinova.mock import MockArm, MockFault
from hapex.core.joint_estimate import ActuatorModel, JointEstimator

PERIOD_S = 0.02
CYCLE_S = JACO2_LIMITS.cycle_period_s
COUNTS = np.asarray(JACO2_LIMITS.encoder_resolution_rad)
ACCEL = np.asarray(JACO2_LIMITS.accel_rad_s2)
MODEL = ActuatorModel(
    lag_tau_s=CALIBRATED.lag_tau_s, lag_order=CALIBRATED.lag_order, reading_age_s=0.004
)


def wanted(k: int) -> np.ndarray:
    """A joint-velocity profile: ramp up, hold, reverse, stop (rad/s, every joint)."""
    t = k * PERIOD_S
    v = 0.25 * math.sin(2.0 * math.pi * t / 1.6) if t < 1.6 else 0.0
    return np.full(6, v) * np.array([1.0, 0.8, 1.2, 1.5, 1.5, 1.5])


def drive(estimate, steps: int = 100, fault_at: int | None = None):  # type: ignore[no-untyped-def]
    """Run the mock arm under the profile with ``estimate(reading, k) -> q`` and
    ``estimate.sent(first, then)``; return the estimate's error in counts at each step."""
    arm = MockArm(dynamics=CALIBRATED)
    arm.connect()
    arm.start()
    ratio = np.asarray(CALIBRATED.velocity_ratio)
    errors = []
    last = np.zeros(6)
    for k in range(steps):
        if fault_at is not None and k == fault_at:
            arm.inject_fault(MockFault.FROZEN_JOINT)
        q = estimate(np.asarray(arm.read_joint_positions_rad()), k)
        errors.append((q - np.asarray(arm.encoder_positions_rad)) / COUNTS)
        qd = wanted(k) / ratio  # sent boosted by the known ratio
        first, then = 0.5 * (last + qd), qd
        estimate.sent(first, then)
        for point in (first, then):
            arm.send_joint_velocity_point(tuple(point))
            arm.firmware_cycle()
        last = qd
    return np.asarray(errors)


class ModelEstimate:
    def __init__(self) -> None:
        self.est = JointEstimator(MODEL, PERIOD_S, CYCLE_S, ACCEL, COUNTS)

    def __call__(self, y: np.ndarray, k: int) -> np.ndarray:
        if k == 0:
            self.est.restart(y)
            return y
        return self.est.estimate(y)

    def sent(self, first: np.ndarray, then: np.ndarray) -> None:
        self.est.commanded(first, then, np.asarray(CALIBRATED.velocity_ratio))


class SentVelocityEstimate:
    """The plain observer: predict with the (reached) velocity sent, correct by 0.3."""

    def __init__(self) -> None:
        self.q: np.ndarray | None = None
        self.qd = np.zeros(6)

    def __call__(self, y: np.ndarray, k: int) -> np.ndarray:
        if self.q is None:
            self.q = y.copy()
            return y
        pred = self.q + self.qd * PERIOD_S
        self.q = pred + 0.3 * (y - pred)
        return self.q

    def sent(self, first: np.ndarray, then: np.ndarray) -> None:
        self.qd = 0.5 * (first + then) * np.asarray(CALIBRATED.velocity_ratio)


def test_the_model_estimate_follows_a_lagging_joint_between_counts() -> None:
    model = drive(ModelEstimate())
    plain = drive(SentVelocityEstimate())
    rms_model = float(np.sqrt(np.mean(model[5:] ** 2)))
    rms_plain = float(np.sqrt(np.mean(plain[5:] ** 2)))
    # Within half a count (the reading's own rounding) and well under the plain prediction,
    # which runs ahead of the lagging joint whenever it speeds up.
    assert rms_model < 0.35, rms_model
    assert rms_model < 0.5 * rms_plain, (rms_model, rms_plain)
    # Standing still at the end, it stays within a count of the true angle.
    assert float(np.max(np.abs(model[-10:]))) < 1.0


def test_a_joint_that_stops_following_restarts_the_estimate_from_the_reading() -> None:
    est = ModelEstimate()
    errors = drive(est, steps=60, fault_at=20)  # joint 1 ignores its commands from step 20
    assert est.est.resets >= 1
    # Joint 1's estimate never runs off more than the reset threshold (plus a step's motion).
    assert float(np.max(np.abs(errors[:, 0]))) < MODEL.reset_counts + 2.0


def test_the_model_rejects_what_it_cannot_be() -> None:
    with pytest.raises(ValueError, match="lag_order"):
        ActuatorModel(lag_order=(3, 1, 1, 1, 1, 1))
    with pytest.raises(ValueError, match="gain"):
        ActuatorModel(gain=0.0)


def _commanded_on_arrays(est: JointEstimator, first, then, ratio) -> None:  # type: ignore[no-untyped-def]
    """JointEstimator.commanded as it was written on arrays (the reference of the floats)."""
    f, t, r = (np.asarray(v, float) for v in (first, then, ratio))
    half = est.substeps // 2
    for cmd in [est._then] + [f] * half + [t] * (est.substeps - 1 - half):
        est._sp = est._sp + np.clip(cmd - est._sp, -est._dv, est._dv)
        goal = r * est._sp
        v_old = est.velocity_rad_s
        est._s1 = est._s1 + est._a * (goal - est._s1)
        est._s2 = np.where(est._two, est._s2 + est._a * (est._s1 - est._s2), est._s1)
        v_new = est.velocity_rad_s
        est.q = est.q + 0.5 * (v_old + v_new) * est.h_s  # type: ignore[operator]
        est._past.append(est.q.copy())  # type: ignore[union-attr]
    est._then = t.copy()


def test_the_model_in_floats_is_the_model_on_arrays_bit_for_bit():
    """Random points (some past the acceleration limit, so the setpoint clips), readings and
    ratios: the estimate and the model's state are the array computation's, bit for bit."""
    rng = np.random.default_rng(4)
    a = JointEstimator(MODEL, PERIOD_S, CYCLE_S, ACCEL, COUNTS)
    b = JointEstimator(MODEL, PERIOD_S, CYCLE_S, ACCEL, COUNTS)
    q0 = rng.normal(0.0, 1.0, 6)
    a.restart(q0)
    b.restart(q0)
    for _ in range(300):
        first, then = rng.normal(0.0, 0.6, 6), rng.normal(0.0, 0.6, 6)
        ratio = rng.uniform(0.7, 1.0, 6)
        a.commanded(first, then, ratio)
        _commanded_on_arrays(b, first, then, ratio)
        y = a.q + rng.normal(0.0, 2.0, 6) * COUNTS  # type: ignore[operator]
        assert a.estimate(y).tobytes() == b.estimate(y).tobytes()
        pairs = ((a._sp, b._sp), (a._s1, b._s1), (a._s2, b._s2))
        for x, z in pairs + ((a.velocity_rad_s, b.velocity_rad_s),):
            assert x.tobytes() == z.tobytes()
        assert all(p.tobytes() == s.tobytes() for p, s in zip(a._past, b._past))
