"""Samples the contact path must not trust: a DAQ status word flagging an error (each bit), a
force that is not a number (from the DAQ or from a calibration that compensates to NaN). Each
trips a latched sensor-fault stop that an ordinary reset does not clear, and such a sample never
counts as a fresh one."""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest
from simrig import EMPTY, make_rig, mock_of, run_on, solve, true_tip

from drivers.kinova.pacer import ZERO
from drivers.optoforce.sensor import ForceSample
from drivers.optoforce.status import ERRORS, OVERLOADS, Fault, encode_status
from hapex.config import ContactConfig
from hapex.core.control import StopReason
from hapex.errors import ConfigError
from hapex.runtime.contact import ContactMonitor
from hapex.runtime.motion import MoveKind
from hapex.runtime.stop import StopLatch
from tests.calibration_factory import calibration

ERROR_BITS = [f for f in Fault if f.value and f in ERRORS]
OVERLOAD_BITS = [f for f in Fault if f.value and f in OVERLOADS]
NAMES = {
    Fault.SENSOR_NOT_DETECTED: "sensor not detected",
    Fault.SENSOR_FAILURE: "sensor failure",
    Fault.SENSOR_TEMPERATURE: "sensor temperature error",
    Fault.DAQ_ERROR: "DAQ error",
    Fault.COMMUNICATION_ERROR: "DAQ communication error",
    Fault.DAQ_ERROR_UNDOCUMENTED: "undocumented DAQ error",
    Fault.SEVERAL_SENSORS: "several sensors in error",
}


def sample(t_s: float, status: int = 0, f=(0.1, -0.1, 0.2)) -> ForceSample:
    return ForceSample(t_s, int(t_s * 100), status, *f)


def test_every_error_bit_of_the_status_word_is_named() -> None:
    assert set(ERROR_BITS) == set(NAMES)  # bits 15, 14, 13, 12, 11, 10 and 3


@pytest.mark.parametrize("bit", ERROR_BITS, ids=lambda f: f.name)
def test_each_status_error_bit_trips_a_sensor_fault_even_at_rest_and_is_not_fresh(bit) -> None:
    latch = StopLatch()
    mon = ContactMonitor(ContactConfig(), latch)
    mon.on_sample(sample(1.00))
    assert mon.last_sample_t_s == 1.00 and not latch.tripped
    mon.armed = False  # between moves: a fault is a fault whatever the mode
    mon.on_sample(sample(1.01, encode_status(bit, faulty_sensor=1)))
    ev = latch.event
    assert ev is not None and ev.reason is StopReason.SENSOR_FAULT
    assert NAMES[bit] in ev.detail
    assert mon.last_sample_t_s == 1.00  # a faulty sample does not count as fresh
    latch.reset()
    assert latch.tripped  # only the operator clears a fault
    # One trip per fault, not one per sample.
    for k in range(5):
        mon.on_sample(sample(1.02 + 0.01 * k, encode_status(bit)))
    assert sum(e.reason is StopReason.SENSOR_FAULT for e in latch.history) == 1


@pytest.mark.parametrize("bit", OVERLOAD_BITS, ids=lambda f: f.name)
def test_an_overload_bit_is_a_contact_not_a_fault(bit) -> None:
    latch = StopLatch()
    mon = ContactMonitor(ContactConfig(), latch)
    # The reading itself saturated low (an overload clips): the flag still stops the arm.
    mon.on_sample(sample(1.0, encode_status(bit), f=(0.1, 0.0, 0.1)))
    assert latch.event is not None and latch.event.reason is StopReason.CONTACT
    assert "overload" in latch.event.detail


@pytest.mark.parametrize(
    "force", [(math.nan, 0.0, 0.0), (0.0, math.inf, 0.0), (0.0, 0.0, -math.inf)]
)
def test_a_non_finite_reading_is_a_sensor_fault_not_no_contact(force) -> None:
    latch = StopLatch()
    mon = ContactMonitor(ContactConfig(), latch)
    mon.on_sample(sample(1.0, f=force))
    assert latch.event is not None and latch.event.reason is StopReason.SENSOR_FAULT
    assert "non-finite" in latch.event.detail
    assert mon.last_sample_t_s is None


_cal = calibration


def test_a_calibration_that_compensates_to_nan_stops_on_a_50_n_push() -> None:
    """The review's case: weight_base_n = [nan, 0, -0.49], then a 50 N sample."""
    cal = _cal(weight_base_n=(math.nan, 0.0, -0.49))
    latch = StopLatch()
    mon = ContactMonitor(ContactConfig(), latch, compensate=lambda s: cal.compensate(s, np.eye(3)))
    mon.on_sample(sample(1.0, f=(50.0, 0.0, 0.0)))
    assert latch.event is not None and latch.event.reason is StopReason.SENSOR_FAULT
    assert "check the calibration" in latch.event.detail


@pytest.mark.parametrize(
    "line",
    [
        "weight_base_n = [nan, 0.0, -0.49]",
        "offset_sensor_n = [0.0, inf, 0.0]",
        "residual_rms_n = nan",
        "lateral_threshold_n = -inf",
    ],
)
def test_a_calibration_file_with_a_non_finite_value_is_refused_naming_file_and_key(
    tmp_path, line
) -> None:
    from hapex.runtime.calibration_store import load_calibration

    key = line.split(" = ")[0]
    text = "\n".join(
        line if ln.startswith(key + " =") else ln for ln in _cal().to_toml().splitlines()
    )
    path = tmp_path / "ISE0A129.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_calibration(path)
    msg = str(e.value)
    assert str(path) in msg and key in msg and "finite" in msg
    assert "\n" not in msg


def test_a_status_fault_mid_probe_stops_the_arm_with_the_fault_named() -> None:
    """A DAQ that keeps streaming with a failed sensor: the probe stops at once."""
    start = np.array([0.63, -0.06, 0.10])
    target = start + np.array([0.0, 0.12, 0.0])
    rig, clock = make_rig(EMPTY, None, solve(start))
    assert rig.sim is not None
    injected: list[float] = []

    async def body():  # type: ignore[no-untyped-def]
        async def later() -> None:
            await clock.sleep(0.4)
            injected.append(clock.now_s())
            rig.sim.sensor.report_status(Fault.SENSOR_FAILURE)  # type: ignore[union-attr]

        task = asyncio.ensure_future(later())
        out = await rig.executor.move_line(target, 0.1, MoveKind.PROBE)
        await task
        return out

    out = run_on(rig, clock, body)
    assert out.reason is StopReason.SENSOR_FAULT and not out.reached
    ev = rig.latch.event
    assert ev is not None and "sensor failure" in ev.detail
    # Tripped on the first flagged sample (one sample period after the injection).
    assert 0.0 < ev.t_s - injected[0] <= 1.0 / rig.profile.sensor.rate_hz + 1e-9
    assert mock_of(rig).velocities_rad_s == ZERO
    assert float(np.linalg.norm(true_tip(rig) - target)) > 0.06
