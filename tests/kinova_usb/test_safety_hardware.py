"""The safety envelope on the real-arm path, against the fake Kinova SDK (compiled C) and the
OptoForce DAQ emulator (``sim://optoforce``): ``--dry-run`` is enforced in the driver, and
nothing moves a real arm without a confirmation."""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest

# What would set a real arm in motion (taking control, angular mode, velocity points, home).
MOVING_CALLS = {
    "StartControlAPI",
    "SetAngularControl",
    "SendBasicTrajectory",
    "SendAdvanceTrajectory",
    "MoveHome",
}


def main(argv: list[str]) -> int:
    from hapex.cli.app import main as hapex_main

    return hapex_main(argv)


@pytest.fixture()
def usb_profile(tmp_path: Path) -> Path:
    """A profile driving a JACO2 through the USB SDK with the DAQ emulator as its sensor."""
    path = tmp_path / "usb-emulated-daq.toml"
    path.write_text(
        'name = "usb-emulated-daq"\n'
        "[drivers]\n"
        'arm = "kinova-usb"\n'
        'sensor = "optoforce-serial"\n'
        'sensor_port = "sim://optoforce"\n'
    )
    return path


@pytest.fixture()
def no_terminal(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("sys.stdin", io.StringIO(""))


def test_dry_run_on_the_usb_arm_reads_the_joints_and_sends_nothing_that_moves(
    fake_sdk, usb_profile, tmp_path, capsys, monkeypatch, no_terminal
):
    monkeypatch.chdir(tmp_path)
    home_deg = [283.0, 163.0, 43.0, 265.0, 257.0, 288.0]
    fake_sdk.set_positions_deg(home_deg)
    code = main(
        ["explore", "--dry-run", "--profile", str(usb_profile), "--grid", "3x3x2", "--json"]
    )
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "Traceback" not in captured.err
    names = fake_sdk.names()
    # It really talked to the arm: connected, read where it is, released the API.
    for expected in ("InitAPI", "GetDevices", "SetActiveDevice", "GetAngularPosition", "CloseAPI"):
        assert expected in names
    assert not MOVING_CALLS & set(names), sorted(MOVING_CALLS & set(names))
    assert not fake_sdk.controlling
    summary = json.loads(captured.out.strip().splitlines()[-1])
    assert summary["dry_run"] is True
    assert summary["arm_joints_deg"] == pytest.approx(home_deg, abs=0.01)
    # The pacing thread ran while the rig was up: its points were stopped in the driver.
    assert summary["withheld_commands"] > 0
    assert summary["first_moves"][0].startswith("enter (0, 0, 0)")
    err = " ".join(captured.err.split())  # rich wraps long lines
    assert "dry run on kinova-usb: arm at joints [283.0, 163.0, 43.0" in err
    assert "motion command(s) withheld by the driver" in err
    assert not (tmp_path / "runs").exists()  # nothing ran, so no run folder


def test_without_a_terminal_and_without_yes_the_real_arm_is_refused_before_any_sdk_call(
    fake_sdk, usb_profile, tmp_path, capsys, no_terminal
):
    code = main(
        [
            "explore",
            "--profile",
            str(usb_profile),
            "--grid",
            "3x3x2",
            "--out",
            str(tmp_path / "run"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("hapex: refusing to move real hardware without a terminal")
    assert len(err.strip().splitlines()) == 1
    assert fake_sdk.names() == []
    assert not (tmp_path / "run").exists()


def test_jog_on_the_real_arm_without_a_terminal_is_refused_too(
    fake_sdk, usb_profile, capsys, no_terminal
):
    code = main(["jog", "--profile", str(usb_profile), "--script", "x+"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("hapex: refusing to move real hardware")
    assert fake_sdk.names() == []


def test_with_yes_the_real_arm_is_connected_and_started(
    fake_sdk, usb_profile, tmp_path, capsys, no_terminal
):
    # The arm refuses control (an SDK error code), so the run ends right after connecting.
    fake_sdk.set_result("StartControlAPI", 7)
    code = main(
        [
            "jog",
            "--profile",
            str(usb_profile),
            "--script",
            "x+",
            "--yes",
            "--out",
            str(tmp_path / "run"),
        ]
    )
    err = capsys.readouterr().err
    assert "About to move the REAL arm (kinova-usb)" in err
    assert "Traceback" not in err
    names = fake_sdk.names()
    assert names[:3] == ["InitAPI", "GetDevices", "SetActiveDevice"]
    assert "StartControlAPI" in names
    assert "SendBasicTrajectory" not in names
    assert names[-1] == "CloseAPI"  # the failed start still released the API
    assert code == 3
    assert (
        err.strip()
        .splitlines()[-1]
        .startswith("hapex: device error: Kinova SDK StartControlAPI returned 7")
    )


def test_a_sensor_missing_after_the_arm_started_still_releases_the_arm(
    fake_sdk, tmp_path, capsys, no_terminal
):
    profile = tmp_path / "usb-no-daq.toml"
    profile.write_text(
        'name = "usb-no-daq"\n[drivers]\narm = "kinova-usb"\nsensor = "optoforce-serial"\n'
        'sensor_port = "/dev/ttyHAPEX-NO-SUCH-DAQ"\n'
    )
    code = main(
        [
            "jog",
            "--profile",
            str(profile),
            "--script",
            "x+",
            "--yes",
            "--out",
            str(tmp_path / "run"),
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert err[-1].startswith("hapex: ") and "/dev/ttyHAPEX-NO-SUCH-DAQ" in err[-1]
    names = fake_sdk.names()
    assert "SetAngularControl" in names  # control was taken before the sensor failed ...
    assert names[-2:] == ["StopControlAPI", "CloseAPI"]  # ... and released after
    assert all(p.actuators == (0.0,) * 7 for p in fake_sdk.points())  # only zero points
    assert not fake_sdk.controlling


def test_the_sensor_calibration_is_found_by_its_serial_number(
    fake_sdk, usb_profile, tmp_path, capfd, monkeypatch, no_terminal
):
    from hapex.runtime.calibration_store import save_calibration
    from tests.calibration_factory import calibration

    monkeypatch.setenv("HAPEX_DATA_DIR", str(tmp_path))  # the user's data folder
    directory = tmp_path / "calibration"
    argv = ["explore", "--dry-run", "--profile", str(usb_profile), "--grid", "2x2x1", "--json"]

    assert main(argv) == 0
    err = " ".join(capfd.readouterr().err.split())
    assert f"hapex: force sensor ISE0A129: no calibration file {directory}/ISE0A129.toml" in err

    cal = calibration(
        offset_sensor_n=(0.1, -0.2, 0.3),
        weight_base_n=(0.0, 0.0, -0.5),
        noise_std_n=(0.02, 0.02, 0.03),
        noise_peak_n=(0.1, 0.1, 0.1),
        residual_rms_n=0.05,
        lateral_margin_ratio=10.0,
    )
    save_calibration(cal, directory / "ISE0A129.toml")
    assert main(argv) == 0
    err = " ".join(capfd.readouterr().err.split())
    assert f"hapex: force sensor ISE0A129: calibration {directory}/ISE0A129.toml" in err
