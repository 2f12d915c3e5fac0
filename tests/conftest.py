"""Test-session environment: nothing a test runs writes into the user's real folders, and the
Rerun viewer's usage analytics are off.

- ``HAPEX_DATA_DIR`` points at a fresh folder, so ``hapex calibrate-sensor`` and anything else
  that writes user files writes there, not into ``~/.local/share/hapex``.
- ``XDG_CONFIG_HOME`` points at a fresh folder holding Rerun's analytics configuration with
  analytics disabled (Rerun reads ``$XDG_CONFIG_HOME/rerun/analytics.json``; on CI, where ``CI``
  is set, Rerun turns them off by itself as well). ``tests/test_view.py`` checks it with
  ``rerun analytics config``.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import pytest

_SESSION_DIR = Path(tempfile.mkdtemp(prefix="hapex-tests-"))


def _isolate_user_folders() -> None:
    data = _SESSION_DIR / "data"
    config = _SESSION_DIR / "config"
    rerun_cfg = config / "rerun" / "analytics.json"
    rerun_cfg.parent.mkdir(parents=True, exist_ok=True)
    rerun_cfg.write_text(
        json.dumps(
            {
                "analytics_enabled": False,
                "analytics_id": "hapex-tests",
                "metadata": {},
                "config_file_path": str(rerun_cfg),
                "data_dir_path": str(data / "rerun-analytics"),
            }
        )
    )
    os.environ["HAPEX_DATA_DIR"] = str(data)
    os.environ["XDG_CONFIG_HOME"] = str(config)


_isolate_user_folders()


# Modules whose tests assert wall-clock behaviour: the real clock's lateness, a pacing thread's
# cycles, timeouts of a serial or CAN stream, a signal sent part-way through a run. ``make test``
# runs the rest on both cores at once (pytest-xdist) and these afterwards on a machine with
# nothing else of the suite running, so a test's deadline never counts another test's CPU.
REALTIME_MODULES = frozenset(
    {
        "kinova_usb/test_calibrate_by_arm.py",
        "kinova_usb/test_kinova_pacing.py",
        "kinova_usb/test_native_pacer.py",
        "kinova_usb/test_real_arm_explore.py",
        "kinova_usb/test_safety_hardware.py",
        "kinova_usb/test_stop_locking.py",
        "test_cli_jog.py",
        "test_jog_stop_pty.py",
        "test_late_steps.py",
        "test_loop_timing.py",
        "test_optoforce_can.py",
        "test_optoforce_cli.py",
        "test_offload.py",
        "test_optoforce_serial.py",
        "test_pacer_doctor.py",
        "test_realtime_explore.py",
        "test_safety.py",
        "test_safety_signals.py",
        "test_sim_speed.py",
    }
)
_TESTS = Path(__file__).resolve().parent


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        rel = item.path.resolve().relative_to(_TESTS).as_posix()
        if rel in REALTIME_MODULES:
            item.add_marker(pytest.mark.realtime)


def pytest_unconfigure(config: object) -> None:
    shutil.rmtree(_SESSION_DIR, ignore_errors=True)
