"""Re-tare at rest whenever the tool has turned since the last tare (no calibration file).

Without a calibration, the offset taken at rest removes the stick's weight only at the
orientation it was taken at: turned to another exploring orientation, the 50 g stick leaves a
lateral bias of up to 2 m g (about 1 N; 0.7 N from the start pose to the exploring
orientations, a third of the 2 N threshold), so the effective threshold would depend on the
direction of the push. Before a probe (the arm at rest, the whole stick in known-free space),
if the turn since the last tare moves the weight's reading by more than ``BIAS_LIMIT_N``
(``|R_now^T w - R_tare^T w|``, w the stick's weight: a turn about the vertical changes
nothing, a roll about a tilted stick does), the rig waits for the arm to stand still and tares
again.

A re-tare is checked against physics first: the reading at rest may change by that predicted
amount plus ``MARGIN_N``. A bigger change means the stick is touching something or the sensor
is "confused" (a false force at rest): the offset is not taken. The caller may first try to
ease the stick off what it touches (``ease``: a graze of under a millimetre reads under the
2 N threshold, so a probe can hold a cell free with the stick resting on a sliver of a real
obstacle a millimetre inside it: the unaligned wall, the run stopped here); if the reading at
rest is then what the weight explains, the tare is taken there. Otherwise a sensor-fault stop
is latched. With a calibration file the weight model already follows the orientation, and
nothing is done.
"""

from __future__ import annotations

import math
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from hapex.core.calibration import GRAVITY_MPS2
from hapex.core.control import StopReason

if TYPE_CHECKING:
    from hapex.runtime.rig import Rig

BIAS_LIMIT_N = 0.2  # a tenth of the lateral threshold
MARGIN_N = 0.5  # noise, vibration and quantisation left in a 0.3 s mean at rest


@dataclass(frozen=True)
class TareRecord:
    """One re-tare: when, how far the sensor had turned, the change of the weight's reading
    that predicted, the lateral bias the old offset left here (N), the new offset (N)."""

    t_s: float
    turn_deg: float
    predicted_change_n: float
    lateral_bias_before_n: float
    offset_n: tuple[float, float, float]
    eased: bool = False  # the stick was eased off a light touch first (it moved)


#: Eases the stick off what it touches at rest, given the unexplained reading (sensor frame,
#: N) and a check that waits at rest and says whether the reading is now explained; True when
#: it is.
EaseFn = Callable[[np.ndarray, Callable[[], Awaitable[bool]]], Awaitable[bool]]


def weight_change_n(rig: Rig, R_tare: np.ndarray, R_now: np.ndarray) -> float:
    """How much the stick's weight reads differently at ``R_now`` than at ``R_tare`` (N)."""
    w = np.array([0.0, 0.0, -rig.profile.tool.stick_mass_kg * GRAVITY_MPS2])
    return float(np.linalg.norm(R_now.T @ w - R_tare.T @ w))


def turn_rad(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """The angle of the rotation between two frames."""
    c = (float(np.trace(R_a.T @ R_b)) - 1.0) / 2.0
    return math.acos(max(-1.0, min(1.0, c)))


async def _rest_mean_n(rig: Rig) -> np.ndarray | None:
    await rig.executor.wait_until_still()
    await rig.clock.sleep(rig.tare_s)
    return rig.rest_mean_n()


async def retare_if_turned(rig: Rig, ease: EaseFn | None = None) -> TareRecord | None:
    """Tare again at rest if the sensor turned since the last tare; None when not needed (or
    when a stop was latched instead)."""
    if rig.tare_R_sensor is None or rig.tare_offset_n is None:
        return None  # a calibration compensates the weight at every orientation
    R_now = rig.sensor_rotation()
    predicted = weight_change_n(rig, rig.tare_R_sensor, R_now)
    if predicted < BIAS_LIMIT_N:
        return None
    turn = turn_rad(rig.tare_R_sensor, R_now)
    mean = await _rest_mean_n(rig)
    if mean is None:
        return None  # no samples: the sample-age check stops the next move
    old = np.asarray(rig.tare_offset_n)
    change = float(np.linalg.norm(mean - old))
    eased = False
    if change > predicted + MARGIN_N and ease is not None:
        w = np.array([0.0, 0.0, -rig.profile.tool.stick_mass_kg * GRAVITY_MPS2])
        residual = (mean - old) - (R_now.T @ w - rig.tare_R_sensor.T @ w)
        latest: list[np.ndarray] = []

        async def explained() -> bool:
            m = await _rest_mean_n(rig)
            if m is None:
                return False
            latest.append(m)
            return float(np.linalg.norm(m - old)) <= predicted + MARGIN_N

        eased = await ease(residual, explained)
        if eased:
            mean = latest[-1]
            change = float(np.linalg.norm(mean - old))
    if change > predicted + MARGIN_N:
        rig.latch.trip(
            StopReason.SENSOR_FAULT,
            rig.clock.now_s(),
            f"re-tare after a {math.degrees(turn):.0f} deg turn: the reading at rest moved "
            f"{change:.2f} N, the stick's weight explains {predicted:.2f} N (is the "
            "stick touching something, or the sensor confused?)",
        )
        return None
    bias = float(np.hypot(mean[0] - old[0], mean[1] - old[1]))
    offset = rig.tare()
    record = TareRecord(rig.clock.now_s(), math.degrees(turn), predicted, bias, offset, eased)
    rig.tares.append(record)
    return record
