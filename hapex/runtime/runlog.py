"""Every run that moves the arm leaves a folder: resolved configuration, log, forces, trajectory.

Layout of ``runs/<UTC time>-<command>/`` (or the ``--out`` folder)::

    config.json      the resolved profile, the command line and versions, written first
    log.txt          timestamped events (appended and flushed as they happen)
    forces.csv       every force sample: t_s, counter, status, fx_n, fy_n, fz_n
    trajectory.csv   every control step: t_s, q1..q6 (rad), tip and reference (m)
    summary.json     the result of the run
    (map files of an exploration: map.json, map.journal, map.bt, map.ply)
"""

from __future__ import annotations

import csv
import json
import platform
import sys
import time
from collections.abc import Iterable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from drivers.optoforce.sensor import ForceSample
from hapex import __version__
from hapex.config import Profile
from hapex.errors import UserError
from hapex.runtime.motion import TrajectoryPoint

RUNS_DIR = Path("runs")


def default_run_dir(command: str) -> Path:
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    return RUNS_DIR / f"{stamp}-{command}"


class RunFolder:
    def __init__(
        self,
        path: Path,
        command: str,
        profile: Profile,
        args: dict[str, Any],
        exist_ok: bool = False,
    ) -> None:
        self.path = Path(path)
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            if not exist_ok and any(self.path.glob("config.json")):
                raise UserError(
                    f"run folder {self.path} already holds a run; use --resume or another --out"
                )
            self._log = open(self.path / "log.txt", "a", buffering=1)  # noqa: SIM115
        except PermissionError:
            raise UserError(f"cannot write the run folder {self.path}: permission denied") from None
        except OSError as e:
            raise UserError(f"cannot create the run folder {self.path}: {e.strerror}") from None
        config = {
            "command": command,
            "argv": sys.argv,
            "args": args,
            "hapex": __version__,
            "python": platform.python_version(),
            "started_utc": datetime.now(UTC).isoformat(),
            "profile": profile.to_dict(),
        }
        name = "config.json" if not (self.path / "config.json").exists() else "config-resume.json"
        (self.path / name).write_text(json.dumps(config, indent=2, default=str))
        self.log(f"{command} started; profile {profile.name} ({profile.source})")

    def log(self, message: str) -> None:
        self._log.write(f"{time.strftime('%H:%M:%S')} {message}\n")

    def write_forces(self, samples: Iterable[ForceSample]) -> None:
        with open(self.path / "forces.csv", "a", newline="") as f:
            w = csv.writer(f)
            if f.tell() == 0:
                w.writerow(["t_s", "counter", "status", "fx_n", "fy_n", "fz_n"])
            for s in samples:
                w.writerow(
                    [
                        f"{s.t_s:.4f}",
                        s.counter,
                        s.status,
                        f"{s.fx_n:.4f}",
                        f"{s.fy_n:.4f}",
                        f"{s.fz_n:.4f}",
                    ]
                )

    def write_trajectory(self, points: Iterable[TrajectoryPoint]) -> None:
        with open(self.path / "trajectory.csv", "a", newline="") as f:
            w = csv.writer(f)
            if f.tell() == 0:
                w.writerow(
                    ["t_s"]
                    + [f"q{i}_rad" for i in range(1, 7)]
                    + ["tip_x_m", "tip_y_m", "tip_z_m", "ref_x_m", "ref_y_m", "ref_z_m"]
                )
            for p in points:
                w.writerow(
                    [f"{p.t_s:.3f}"]
                    + [f"{v:.6f}" for v in p.q_rad]
                    + [f"{v:.5f}" for v in p.tip_m]
                    + [f"{v:.5f}" for v in p.ref_m]
                )

    def write_summary(self, summary: dict[str, Any]) -> None:
        (self.path / "summary.json").write_text(json.dumps(summary, indent=2, default=str))

    def close(self) -> None:
        self._log.close()
