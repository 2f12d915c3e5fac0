"""On the real-arm path (the fake Kinova SDK and the DAQ emulator on a pty): the profile's
``[sensor] rate_hz`` / ``filter_hz`` reach the DAQ as its configuration bytes and
``[contact] stale_after_s`` is the stream's stale time; a calibration named by a path in the
profile is used, and a broken one (a non-finite value, a missing file) is one line, exit 2."""

from __future__ import annotations

import io
import math
from pathlib import Path

import pytest

from drivers.optoforce.protocol import Filter, Speed, config_frame


def main(argv: list[str]) -> int:
    from hapex.cli.app import main as hapex_main

    return hapex_main(argv)


@pytest.fixture()
def no_terminal(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("sys.stdin", io.StringIO(""))


def write_profile(tmp_path: Path, extra: str = "", drivers_extra: str = "") -> Path:
    path = tmp_path / "usb-daq.toml"
    path.write_text(
        'name = "usb-daq"\n[drivers]\narm = "kinova-usb"\nsensor = "optoforce-serial"\n'
        'sensor_port = "sim://optoforce"\n' + drivers_extra + extra
    )
    return path


def dry_run(profile: Path) -> list[str]:
    return ["explore", "--dry-run", "--profile", str(profile), "--grid", "2x2x1", "--json"]


@pytest.fixture()
def captured_sensor(monkeypatch: pytest.MonkeyPatch) -> dict[str, object]:
    """The DAQ stream the hardware rig builds, and the emulator behind its pty."""
    import drivers.optoforce.serial_transport as st
    import hapex.runtime.hardware as hw

    seen: dict[str, object] = {}
    make_sensor = hw.sensor_for_port
    make_emulator = st.emulator_from_url

    def sensor_for_port(port, **kw):  # type: ignore[no-untyped-def]
        seen["sensor"] = s = make_sensor(port, **kw)
        return s

    def emulator_from_url(url):  # type: ignore[no-untyped-def]
        seen["emulator"] = e = make_emulator(url)
        return e

    monkeypatch.setattr(hw, "sensor_for_port", sensor_for_port)
    monkeypatch.setattr(st, "emulator_from_url", emulator_from_url)
    return seen


def test_the_profiles_rate_filter_and_stale_time_reach_the_daq(
    fake_sdk, tmp_path, capsys, no_terminal, captured_sensor
):
    profile = write_profile(
        tmp_path, "[sensor]\nrate_hz = 333.333\nfilter_hz = 50.0\n[contact]\nstale_after_s = 0.03\n"
    )
    code = main(dry_run(profile))
    err = capsys.readouterr().err
    assert code == 0, err
    sensor = captured_sensor["sensor"]
    emulator = captured_sensor["emulator"]
    assert sensor.speed is Speed.HZ_333 and sensor.filter is Filter.HZ_50  # type: ignore[attr-defined]
    assert sensor.stale_after_s == pytest.approx(0.03)  # type: ignore[attr-defined]
    # The configuration frame on the wire: speed byte 3, filter byte 3.
    assert config_frame(Speed.HZ_333, Filter.HZ_50) in bytes(emulator.host_bytes)  # type: ignore[attr-defined]
    assert config_frame(Speed.HZ_100, Filter.HZ_15) not in bytes(emulator.host_bytes)  # type: ignore[attr-defined]


@pytest.mark.parametrize(
    ("section", "message"),
    [
        ("[sensor]\nrate_hz = 200.0\n", "[sensor] rate_hz: unsupported DAQ rate 200 Hz"),
        ("[sensor]\nfilter_hz = 20.0\n", "[sensor] filter_hz: unsupported DAQ filter 20.0 Hz"),
        (
            "[sensor]\nrate_hz = 10.0\n[contact]\nstale_after_s = 0.05\n",
            "stale_after_s 0.05 s is under 1.5 sample periods at 10 Hz",
        ),
    ],
)
def test_daq_settings_the_daq_does_not_have_are_one_line_exit_2_before_any_device(
    fake_sdk, tmp_path, capsys, no_terminal, section, message
):
    code = main(dry_run(write_profile(tmp_path, section)))
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("hapex: ") and message in err[0], err
    assert fake_sdk.names() == []


def _calibration_text(weight: str = "[0.0, 0.0, -0.49]") -> str:
    from tests.calibration_factory import calibration

    cal = calibration(
        offset_sensor_n=(0.1, -0.2, 0.3),
        noise_std_n=(0.02, 0.02, 0.03),
        noise_peak_n=(0.1, 0.1, 0.1),
        residual_rms_n=0.05,
        lateral_margin_ratio=10.0,
    )
    return "\n".join(
        f"weight_base_n = {weight}" if ln.startswith("weight_base_n") else ln
        for ln in cal.to_toml().splitlines()
    )


def test_a_calibration_named_by_a_path_with_a_slash_is_used(fake_sdk, tmp_path, capfd, no_terminal):
    path = tmp_path / "cals" / "mine.toml"
    path.parent.mkdir()
    path.write_text(_calibration_text())
    profile = write_profile(tmp_path, drivers_extra=f'calibration = "{path}"\n')
    code = main(dry_run(profile))
    err = " ".join(capfd.readouterr().err.split())
    assert code == 0, err
    assert "Traceback" not in err
    assert f"hapex: force sensor: calibration {path} (named by the profile)" in err


@pytest.mark.parametrize("weight", ["[nan, 0.0, -0.49]", "[0.0, inf, -0.49]"])
def test_a_calibration_with_a_non_finite_value_is_refused_with_exit_2_naming_the_file(
    fake_sdk, tmp_path, capsys, no_terminal, weight
):
    path = tmp_path / "cals" / "ISE0A129.toml"
    path.parent.mkdir()
    path.write_text(_calibration_text(weight))
    assert not all(math.isfinite(float(v)) for v in weight.strip("[]").split(","))
    profile = write_profile(tmp_path, drivers_extra=f'calibration = "{path}"\n')
    code = main(dry_run(profile))
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("hapex: "), err
    assert str(path) in err[0] and "weight_base_n" in err[0] and "finite" in err[0]
    assert fake_sdk.names() == []  # refused before any device was touched


def test_a_missing_calibration_path_is_one_line_exit_2(fake_sdk, tmp_path, capsys, no_terminal):
    profile = write_profile(tmp_path, drivers_extra='calibration = "no/such/cal.toml"\n')
    code = main(dry_run(profile))
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("hapex: calibration file not found: ")
    assert "no/such/cal.toml" in err[0]


_REPORT = """model = "OMD-30-SE-100N"
serial = "TEST0001"
source = "a made-up unit for the test"
[fx]
capacity_n = 30.0
counts_at_capacity = 6000
[fy]
capacity_n = 30.0
counts_at_capacity = 6000
[fz]
capacity_n = 100.0
counts_at_capacity = 10000
"""


def test_the_profiles_sensitivity_report_scales_the_real_daqs_counts(
    fake_sdk, tmp_path, capsys, no_terminal, captured_sensor
):
    path = tmp_path / "OMD-30.toml"
    path.write_text(_REPORT)
    profile = write_profile(tmp_path, drivers_extra=f'sensitivity_report = "{path}"\n')
    code = main(dry_run(profile))
    assert code == 0, capsys.readouterr().err
    report = captured_sensor["sensor"].report  # type: ignore[attr-defined]
    assert report.model == "OMD-30-SE-100N"
    # 200 counts per N laterally, 100 axially: not the OMD-20-SE-40N's 500 / 400.
    assert report.to_newtons((400, -200, 250)) == pytest.approx((2.0, -1.0, 2.5))


def test_without_a_report_the_real_daq_uses_the_omd_20_nominal_figures(
    fake_sdk, tmp_path, capsys, no_terminal, captured_sensor
):
    code = main(dry_run(write_profile(tmp_path)))
    assert code == 0, capsys.readouterr().err
    report = captured_sensor["sensor"].report  # type: ignore[attr-defined]
    assert report.model == "OMD-20-SE-40N" and report.fz.counts_per_n == pytest.approx(400.0)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (None, "sensitivity report not found"),
        ("model = 'x'\n[fx]\ncapacity_n = 1.0\n", "missing [fy] table"),
        ("not toml [", "is not valid TOML"),
    ],
)
def test_a_missing_or_broken_sensitivity_report_is_one_line_exit_2_before_any_device(
    fake_sdk, tmp_path, capsys, no_terminal, text, message
):
    path = tmp_path / "report.toml"
    if text is not None:
        path.write_text(text if "fx" not in text else text + "counts_at_capacity = 100\n")
    profile = write_profile(tmp_path, drivers_extra=f'sensitivity_report = "{path}"\n')
    code = main(dry_run(profile))
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("hapex: ") and message in err[0], err
    assert "sensitivity_report" in err[0]
    assert fake_sdk.names() == []
