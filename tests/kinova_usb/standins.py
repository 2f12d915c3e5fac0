"""Test-local stand-ins for the lead's drivers/kinova/mock.py and pacer.py, used ONLY while
those files are absent from this worktree (they are written concurrently on main). Once they
exist, :func:`install` does nothing and the real modules are used.
"""

from __future__ import annotations

import importlib.util
import sys
import types
from collections.abc import Sequence
from pathlib import Path
from typing import Any


def _kinova_dir() -> Path:
    spec = importlib.util.find_spec("drivers")
    assert spec is not None and spec.origin is not None
    return Path(spec.origin).parent / "kinova"


def _make_mock_arm() -> type:
    from drivers.kinova.arm import DOF, JACO2_HOME_RAD, Arm

    class MockArm(Arm):
        def __init__(self) -> None:
            self.q = list(JACO2_HOME_RAD)
            self.points: list[tuple[float, ...]] = []

        def connect(self) -> None: ...
        def close(self) -> None: ...
        def start(self) -> None: ...
        def stop(self) -> None: ...
        def home(self) -> None: ...

        def read_joint_positions_rad(self) -> tuple[float, ...]:
            return tuple(self.q)

        def send_joint_velocity_point(self, qd_rad_s: Sequence[float]) -> None:
            assert len(qd_rad_s) == DOF
            self.points.append(tuple(qd_rad_s))

    return MockArm


class _VelocityPacer:
    """The interface of drivers.kinova.pacer.VelocityPacer: one point per cycle, zero if stale."""

    def __init__(self, arm: Any, stale_after_s: float = 0.025) -> None:
        self._arm = arm
        self._stale_after_s = stale_after_s
        self._command: tuple[float, ...] = (0.0,) * 6
        self._time_s: float | None = None

    def set_command(self, qd_rad_s: Sequence[float], now_s: float) -> None:
        self._command, self._time_s = tuple(qd_rad_s), now_s

    def zero(self, now_s: float) -> None:
        self.set_command((0.0,) * 6, now_s)

    def cycle(self, now_s: float) -> tuple[float, ...]:
        fresh = self._time_s is not None and now_s - self._time_s <= self._stale_after_s
        point = self._command if fresh else (0.0,) * 6
        self._arm.send_joint_velocity_point(point)
        return point


def install() -> None:
    kinova = _kinova_dir()
    if not (kinova / "mock.py").exists() and "drivers.kinova.mock" not in sys.modules:
        mock = types.ModuleType("drivers.kinova.mock")
        cache: dict[str, type] = {}

        def __getattr__(name: str) -> type:
            if name != "MockArm":
                raise AttributeError(name)
            if name not in cache:
                cache[name] = _make_mock_arm()
            return cache[name]

        mock.__getattr__ = __getattr__  # type: ignore[method-assign]
        sys.modules["drivers.kinova.mock"] = mock
    if not (kinova / "pacer.py").exists() and "drivers.kinova.pacer" not in sys.modules:
        pacer = types.ModuleType("drivers.kinova.pacer")
        pacer.VelocityPacer = _VelocityPacer  # type: ignore[attr-defined]
        sys.modules["drivers.kinova.pacer"] = pacer
