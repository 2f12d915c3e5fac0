"""hapex doctor through the real command line (hapex.cli.app.main, and a subprocess).

hapex.cli.app is imported inside the tests so that, should the app fail to import, only these
tests fail instead of the whole collection.
"""

import os
import subprocess
from pathlib import Path


def main(argv):
    from hapex.cli.app import main as hapex_main  # imported here: see the module docstring

    return hapex_main(argv)


PROJECT = Path(__file__).resolve().parents[2]
HAPEX = PROJECT / ".venv" / "bin" / "hapex"


def test_doctor_through_main_with_a_simulated_profile(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("HAPEX_KINOVA_SDK_DIR", str(tmp_path))
    sim = tmp_path / "sim.toml"
    sim.write_text('name = "sim"\n')
    assert main(["doctor", "--profile", str(sim)]) == 0
    out = capsys.readouterr().out
    assert "runs on the simulated rig" in out


def test_doctor_through_main_unknown_profile_is_one_line_exit_2(capsys):
    assert main(["doctor", "--profile", "no-such-profile"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("hapex: unknown profile 'no-such-profile'")
    assert len(err.strip().splitlines()) == 1


def test_doctor_subprocess_usb_profile_without_hardware_exits_2(tmp_path):
    env = {**os.environ, "HAPEX_KINOVA_SDK_DIR": str(tmp_path)}
    result = subprocess.run(
        [str(HAPEX), "doctor", "--profile", "jaco2-usb"],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2, result.stdout + result.stderr
    assert "Kinova SDK not found" in result.stdout
    assert "jaco2-usb needs hardware that is not ready" in result.stdout
    assert "Traceback" not in result.stderr
