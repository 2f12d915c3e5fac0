"""Who puts the tool in each calibration orientation: the operator by hand, or the arm.

:class:`OrientationSource` is the seam. ``HandOrientationSource`` prompts the operator (the
prompt function can be scripted for tests); ``SimArmOrientationSource`` turns the simulated
tool by setting the orientation of the simulated stick's load model, so the simulated weight
reading depends on the orientation the flow asks for. An arm-driven source for the real (or
fully simulated) arm plugs in here: it moves the arm and returns the measured R_base_sensor.
"""

from __future__ import annotations

import asyncio
from abc import ABC, abstractmethod
from collections.abc import Awaitable, Callable
from dataclasses import dataclass

import numpy as np

from drivers.clock import ClockLike
from hapex.core.calibration import GRAVITY_MPS2

Prompt = Callable[[str], Awaitable[str]]


def _frame(stick_dir: tuple[float, float, float], x_dir: tuple[float, float, float]) -> np.ndarray:
    z = np.asarray(stick_dir, dtype=float)
    x = np.asarray(x_dir, dtype=float)
    return np.column_stack([x, np.cross(z, x), z])


@dataclass(frozen=True)
class Orientation:
    """A calibration pose: R_base_sensor (columns: sensor x, y, z in the base frame)."""

    name: str
    instruction: str
    R_base_sensor: np.ndarray


# Stick directions and rolls chosen so weight and offset separate well (the design matrix of
# hapex.core.calibration.fit_weight is well conditioned for this set).
CALIBRATION_ORIENTATIONS: tuple[Orientation, ...] = (
    Orientation(
        "forward",
        "stick horizontal pointing forward, sensor x mark up",
        _frame((1, 0, 0), (0, 0, 1)),
    ),
    Orientation(
        "down", "stick pointing straight down, sensor x mark forward", _frame((0, 0, -1), (1, 0, 0))
    ),
    Orientation(
        "left", "stick horizontal pointing left, sensor x mark up", _frame((0, 1, 0), (0, 0, 1))
    ),
    Orientation(
        "forward-rolled",
        "stick horizontal pointing forward, sensor x mark left",
        _frame((1, 0, 0), (0, 1, 0)),
    ),
    Orientation(
        "up", "stick pointing straight up, sensor x mark forward", _frame((0, 0, 1), (1, 0, 0))
    ),
    Orientation(
        "right",
        "stick horizontal pointing right, sensor x mark down",
        _frame((0, -1, 0), (0, 0, -1)),
    ),
)


class OrientationSource(ABC):
    """Puts the tool in calibration orientations and at rest."""

    orientations: tuple[Orientation, ...] = CALIBRATION_ORIENTATIONS

    @abstractmethod
    async def hold(self, orientation: Orientation, step: str) -> np.ndarray:
        """Bring the tool to ``orientation`` at rest; return the R_base_sensor achieved."""

    @abstractmethod
    async def compress_dome(self) -> None:
        """Have the sensor dome strongly compressed (clears the "confused" state)."""


async def console_prompt(text: str) -> str:
    """Ask on the terminal without blocking the event loop (samples keep flowing)."""
    return await asyncio.get_running_loop().run_in_executor(None, input, text)


class HandOrientationSource(OrientationSource):
    """The operator holds the tool; each step is a prompt answered with Enter.

    ``on_hold`` (optional) is told the orientation the operator was asked for (on the
    simulated rig it turns the simulated tool the way the operator would).
    """

    def __init__(
        self,
        prompt: Prompt = console_prompt,
        on_hold: Callable[[np.ndarray], None] | None = None,
        on_compress: Callable[[], Awaitable[None]] | None = None,
    ) -> None:
        self.prompt = prompt
        self.on_hold = on_hold
        self.on_compress = on_compress

    async def hold(self, orientation: Orientation, step: str) -> np.ndarray:
        await self.prompt(f"{step}: hold the tool still, {orientation.instruction}; press Enter ")
        if self.on_hold is not None:
            self.on_hold(orientation.R_base_sensor)
        return orientation.R_base_sensor

    async def compress_dome(self) -> None:
        await self.prompt(
            "press the stick firmly along its axis against a hard surface for 2 s, release, "
            "then press Enter "
        )
        if self.on_compress is not None:
            await self.on_compress()


class ArmOrientationSource(OrientationSource):
    """The arm puts the tool in each orientation: ``move(R_base_sensor)`` moves there, waits
    until the arm is still and returns the R_base_sensor measured from the joint encoders.

    ``orientations`` can be replaced by poses the arm reaches safely where it stands.
    ``compress`` (optional) presses the stick on a known surface; without it the operator is
    asked through ``prompt``.
    """

    def __init__(
        self,
        move: Callable[[np.ndarray], Awaitable[np.ndarray]],
        orientations: tuple[Orientation, ...] = CALIBRATION_ORIENTATIONS,
        compress: Callable[[], Awaitable[None]] | None = None,
        prompt: Prompt = console_prompt,
    ) -> None:
        self.move = move
        self.orientations = orientations
        self.compress = compress
        self.prompt = prompt

    async def hold(self, orientation: Orientation, step: str) -> np.ndarray:
        return np.asarray(await self.move(orientation.R_base_sensor), dtype=float)

    async def compress_dome(self) -> None:
        if self.compress is not None:
            await self.compress()
        else:
            await self.prompt(
                "press the stick firmly along its axis for 2 s, release, then press Enter "
            )


class StickLoadModel:
    """The simulated stick's load on the sensor with no contact (a ``force_source``).

    ``f_sensor = R_base_sensor.T @ (0, 0, -m g) + (0, 0, preload_n + press_n)``: the weight
    in the current orientation, the cap's axial preload on the dome, and any extra axial press
    (an operator compressing the dome). Newtons, sensor frame.
    """

    def __init__(self, stick_mass_kg: float, preload_n: float = 2.0) -> None:
        self.stick_mass_kg = stick_mass_kg
        self.preload_n = preload_n
        self.press_n = 0.0
        self.R_base_sensor = CALIBRATION_ORIENTATIONS[0].R_base_sensor

    @property
    def weight_n(self) -> float:
        return self.stick_mass_kg * GRAVITY_MPS2

    def __call__(self, t_s: float) -> tuple[float, float, float]:
        w = self.R_base_sensor.T @ np.array([0.0, 0.0, -self.weight_n])
        return (float(w[0]), float(w[1]), float(w[2]) + self.preload_n + self.press_n)


class SimArmOrientationSource(OrientationSource):
    """The simulated rig turns the tool itself (stand-in for the arm until it is plugged in)."""

    def __init__(
        self, model: StickLoadModel, clock: ClockLike, settle_s: float = 0.3, press_n: float = 20.0
    ) -> None:
        self.model = model
        self.clock = clock
        self.settle_s = settle_s
        self.press_n = press_n

    async def hold(self, orientation: Orientation, step: str) -> np.ndarray:
        self.model.R_base_sensor = orientation.R_base_sensor
        await self.clock.sleep_until(self.clock.now_s() + self.settle_s)
        return orientation.R_base_sensor

    async def compress_dome(self) -> None:
        await press_dome(self.model, self.clock, self.press_n)


async def press_dome(model: StickLoadModel, clock: ClockLike, press_n: float = 20.0) -> None:
    """Press the simulated stick axially for 0.5 s, then release and let it settle."""
    model.press_n = press_n
    await clock.sleep_until(clock.now_s() + 0.5)
    model.press_n = 0.0
    await clock.sleep_until(clock.now_s() + 0.3)
