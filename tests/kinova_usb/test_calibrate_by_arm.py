"""`hapex calibrate-sensor` with the arm turning the tool: through the C fake SDK (the arm) and
the DAQ emulator on a pty (the sensor), end to end."""

from pathlib import Path

from hapex.cli.app import main

PROFILE = Path(__file__).resolve().parents[2] / "profiles" / "jaco2-usb.toml"


def usb_profile_with_emulator(tmp_path: Path) -> Path:
    text = PROFILE.read_text()
    lines = [
        'sensor_port = "sim://optoforce"' if line.strip().startswith("sensor_port") else line
        for line in text.splitlines()
    ]
    out = tmp_path / "usb-emulated.toml"
    out.write_text("\n".join(lines) + "\n")
    return out


def test_the_arm_turns_the_tool_through_the_calibration_orientations(fake_sdk, tmp_path, capsys):
    profile = usb_profile_with_emulator(tmp_path)
    # The arm stands near its ready pose (as an operator would leave it), so the test times the
    # calibration turns, not a long move from the factory home pose.
    from hapex.config import load_profile

    ready = list(load_profile(str(profile)).arm.ready_deg)
    fake_sdk.set_positions_deg([v + 3.0 for v in ready])
    code = main(
        [
            "calibrate-sensor",
            "--profile",
            str(profile),
            "--yes",
            "--out",
            str(tmp_path),
            "--rest-s",
            "0.3",
            "--hold-s",
            "0.2",
        ]
    )
    out = capsys.readouterr()
    assert code == 0, out.err
    assert "About to move the REAL arm" in out.err + out.out
    written = list(tmp_path.glob("ISE0A129.toml"))
    assert written, out.out
    calls = [c.name for c in fake_sdk.calls()]
    # The arm was driven by velocity points (the turns), and released at the end.
    assert calls.count("SendBasicTrajectory") + calls.count("SendAdvanceTrajectory") > 100
    assert "StartControlAPI" in calls and calls[-1] in ("CloseAPI", "StopControlAPI")
    # Every orientation was held: one line per measured orientation.
    assert (out.out + out.err).count(": mean (") >= 1 + 4


def test_without_a_terminal_or_yes_the_arm_is_not_moved(fake_sdk, tmp_path, capsys, monkeypatch):
    profile = usb_profile_with_emulator(tmp_path)
    monkeypatch.setattr("sys.stdin.isatty", lambda: False)
    code = main(["calibrate-sensor", "--profile", str(profile), "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2
    assert "refusing to move real hardware" in err
    names = [c.name for c in fake_sdk.calls()]
    assert "SendBasicTrajectory" not in names and "StartControlAPI" not in names


def test_a_port_with_the_mock_arm_asks_for_hand_calibration(tmp_path, capsys):
    code = main(["calibrate-sensor", "--port", "sim://optoforce", "--out", str(tmp_path)])
    assert code == 2
    assert "calibrate --by-hand" in capsys.readouterr().err
