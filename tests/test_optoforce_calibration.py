"""Calibration math, the guided flow, and `hapex calibrate-sensor` end to end on the sim."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from drivers.optoforce.sim import SimulatedSensor
from hapex.cli.app import main
from hapex.core.calibration import (
    GRAVITY_MPS2,
    Calibration,
    CalibrationError,
    OrientationReading,
    calibration_filename,
    check_thresholds,
    detect_confused,
    fit_weight,
    noise_floor,
    tare,
)
from hapex.errors import ConfigError
from hapex.runtime.calibration_flow import FlowSettings, SensorConfused, run_calibration
from hapex.runtime.calibration_store import load_calibration
from hapex.runtime.clock import SimClock
from hapex.runtime.orientation import (
    CALIBRATION_ORIENTATIONS,
    ArmOrientationSource,
    HandOrientationSource,
    SimArmOrientationSource,
    StickLoadModel,
)
from tests.calibration_factory import calibration

HEAVY_STICK_KG = 0.3  # 2.94 N: enough to trip the 2 N lateral threshold uncompensated


def rot(axis, angle_rad):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle_rad) * K + (1 - np.cos(angle_rad)) * K @ K


# ------------------------------------------------------------------------------ core


def test_fit_recovers_weight_and_offset_from_exact_readings():
    w = np.array([0.1, -0.05, -2.9])
    o = np.array([0.3, -0.2, 1.8])
    readings = [
        OrientationReading.of(p.R_base_sensor, p.R_base_sensor.T @ w + o)
        for p in CALIBRATION_ORIENTATIONS
    ]
    fit = fit_weight(readings)
    assert fit.weight_base_n == pytest.approx(tuple(w), abs=1e-9)
    assert fit.offset_sensor_n == pytest.approx(tuple(o), abs=1e-9)
    assert fit.residual_max_n < 1e-9 and fit.weight_n == pytest.approx(np.linalg.norm(w))


def test_fit_with_noisy_readings_stays_close():
    rng = np.random.default_rng(0)
    w, o = np.array([0, 0, -0.49]), np.array([0.0, 0.0, 2.0])
    readings = [
        OrientationReading.of(p.R_base_sensor, p.R_base_sensor.T @ w + o + rng.normal(0, 0.01, 3))
        for p in CALIBRATION_ORIENTATIONS
    ]
    fit = fit_weight(readings)
    assert np.allclose(fit.weight_base_n, w, atol=0.02)
    assert np.allclose(fit.offset_sensor_n, o, atol=0.02)


def test_too_few_or_too_similar_orientations_are_refused():
    R = CALIBRATION_ORIENTATIONS[0].R_base_sensor
    same_axis = [OrientationReading.of(R @ rot((0, 0, 1), a), (0, 0, 1)) for a in (0, 1, 2, 3)]
    with pytest.raises(CalibrationError, match="too similar"):
        fit_weight(same_axis)
    with pytest.raises(CalibrationError, match="at least 3"):
        fit_weight(same_axis[:2])
    with pytest.raises(CalibrationError, match="rotation"):
        OrientationReading.of(np.eye(3) * 2, (0, 0, 0))


def test_tare_and_noise_floor():
    f = [(0.0, 0.0, 1.0), (0.2, 0.0, 1.2), (-0.2, 0.0, 0.8), (0.0, 0.0, 1.0)]
    assert tare(f) == pytest.approx((0.0, 0.0, 1.0))
    nf = noise_floor(f)
    assert nf.peak_n == pytest.approx((0.2, 0.0, 0.2))
    assert nf.lateral_peak_n == pytest.approx(0.2) and nf.axial_peak_n == pytest.approx(0.2)
    assert nf.std_n[0] == pytest.approx(np.std([0, 0.2, -0.2, 0], ddof=1))


def test_threshold_check_says_by_how_much():
    nf = noise_floor([(0.5, 0, 0), (-0.5, 0, 0), (0, 0, 0.1), (0, 0, -0.1)])
    good = check_thresholds(nf, 0.0, 2.0, 4.0)
    assert good.ok and good.lateral_ratio == pytest.approx(4.0)
    assert good.axial_ratio == pytest.approx(40)
    assert "4.0x" in good.lines()[0] and "margin 1.50 N" in good.lines()[0]
    bad = check_thresholds(nf, 0.6, 2.0, 4.0)  # a sloppy weight fit eats the margin
    assert not bad.ok and "TOO CLOSE" in bad.lines()[0]


def test_confused_sensor_detection_and_instruction():
    c = detect_confused((0.1, 0.0, 12.0), stick_weight_n=0.5 + 3.0)
    assert c.confused and "compress" in c.instruction and "z +12.0 N" in c.instruction
    assert not detect_confused((0.1, 0.0, 2.4), stick_weight_n=3.5).confused
    # Against a previous calibration the allowed drift is tighter.
    assert detect_confused((0.0, 0.0, 5.5), expected_rest_n=(0.0, 0.0, 2.0)).confused
    assert not detect_confused((0.0, 0.1, 2.3), expected_rest_n=(0.0, 0.0, 2.0)).confused


def make_cal(**kw) -> Calibration:
    return calibration(
        **{
            "weight_base_n": (0.0, 0.0, -2.94),
            "sensitivity_model": "OMD-20-SE-40N",
            "created_utc": "2026-01-01T00:00:00Z",
            **kw,
        }
    )


def test_calibration_toml_roundtrip_and_corrupt_files(tmp_path):
    cal = make_cal()
    assert Calibration.from_toml(cal.to_toml()) == cal
    p = tmp_path / "bad.toml"
    p.write_text(cal.to_toml().replace("orientations = 6", "orientations = 'six'"))
    with pytest.raises(ConfigError):
        load_calibration(p)
    p.write_text("sensor_serial = 'X'\n")
    with pytest.raises(ConfigError, match="missing"):
        load_calibration(p)
    with pytest.raises(ConfigError, match="not found"):
        load_calibration(tmp_path / "none.toml")
    assert calibration_filename("ISE0A129") == "ISE0A129.toml"
    with pytest.raises(ConfigError):
        calibration_filename("../etc/passwd")


def test_compensate_removes_offset_and_weight_at_any_orientation():
    from drivers.optoforce.sensor import ForceSample

    cal = make_cal()
    R = rot((0, 1, 0), 1.2) @ rot((1, 0, 0), -0.4)
    reading = R.T @ np.array(cal.weight_base_n) + np.array(cal.offset_sensor_n)
    s = ForceSample(0.0, 0, 0, *reading)
    assert cal.compensate(s, R) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    touched = ForceSample(0.0, 0, 0, reading[0] + 2.5, reading[1], reading[2])
    assert cal.compensate(touched, R) == pytest.approx((2.5, 0.0, 0.0), abs=1e-12)


# ------------------------------------------------------------------------------ flow


def sim_rig(mass_kg=HEAVY_STICK_KG, seed=0, **sensor_kw):
    clock = SimClock()
    model = StickLoadModel(mass_kg)
    sensor = SimulatedSensor(model, clock, seed=seed, **sensor_kw)
    return clock, model, sensor


FAST = FlowSettings(rest_s=0.5, hold_s=0.3, stick_weight_n=HEAVY_STICK_KG * GRAVITY_MPS2)


def run_flow(clock, sensor, source, settings=FAST, lines=None):
    async def main():
        async with sensor:
            return await run_calibration(
                sensor,
                source,
                clock,
                sensor.serial_number,
                settings,
                (lines.append if lines is not None else (lambda _: None)),
            )

    return clock.run(main())


def test_flow_on_the_sim_finds_the_stick_weight_and_preload():
    clock, model, sensor = sim_rig()
    result = run_flow(clock, sensor, SimArmOrientationSource(model, clock))
    fit = result.fit
    assert fit.weight_base_n == pytest.approx((0, 0, -HEAVY_STICK_KG * GRAVITY_MPS2), abs=0.03)
    assert fit.offset_sensor_n == pytest.approx((0, 0, model.preload_n), abs=0.03)
    assert result.calibration.lateral_margin_ratio > 2.0 and not result.confusion.confused


def test_flow_detects_a_confused_sensor_and_recovers_after_compression():
    clock, model, sensor = sim_rig()
    sensor.inject_false_offset((0.0, 0.0, 10.0))
    lines: list[str] = []
    result = run_flow(clock, sensor, SimArmOrientationSource(model, clock), lines=lines)
    assert any("CONFUSED SENSOR" in line and "compress" in line for line in lines)
    assert result.fit.offset_sensor_n[2] == pytest.approx(model.preload_n, abs=0.05)


def test_previous_calibration_catches_a_smaller_false_force():
    # 4 N on z is within the no-reference allowance (stick weight + preload + 5 N) but far from
    # what this sensor read last time: only the previous calibration exposes it.
    clock, model, sensor = sim_rig()
    first = run_flow(clock, sensor, SimArmOrientationSource(model, clock)).calibration
    for previous, expect_confused in ((None, False), (first, True)):
        clock, model, sensor = sim_rig(seed=5)
        sensor.inject_false_offset((0.0, 0.0, 4.0))
        lines: list[str] = []

        async def main(previous=previous, clock=clock, model=model, sensor=sensor, lines=lines):
            async with sensor:
                return await run_calibration(
                    sensor,
                    SimArmOrientationSource(model, clock),
                    clock,
                    "SIM00000",
                    FAST,
                    lines.append,
                    previous,
                )

        clock.run(main())
        assert any("CONFUSED" in line for line in lines) is expect_confused


def test_flow_gives_up_when_the_sensor_stays_confused():
    clock, model, sensor = sim_rig(compression_reset_n=1e9)
    sensor.inject_false_offset((0.0, 0.0, 10.0))
    with pytest.raises(SensorConfused, match="still confused"):
        run_flow(clock, sensor, SimArmOrientationSource(model, clock))


def test_arm_source_uses_the_measured_orientation_not_the_requested_one():
    # The arm lands 3 degrees off each requested pose; the fit must use what was measured.
    clock, model, sensor = sim_rig()
    tilt = rot((1, 1, 0), np.radians(3))

    async def move(R):
        model.R_base_sensor = tilt @ R
        await clock.sleep_until(clock.now_s() + 0.2)
        return model.R_base_sensor

    settings = FlowSettings(rest_s=0.5, hold_s=1.0, stick_weight_n=HEAVY_STICK_KG * GRAVITY_MPS2)
    result = run_flow(clock, sensor, ArmOrientationSource(move), settings)
    assert result.fit.weight_base_n == pytest.approx(
        (0, 0, -HEAVY_STICK_KG * GRAVITY_MPS2), abs=0.03
    )
    assert result.fit.residual_max_n < 0.05


def test_by_hand_flow_prompts_for_every_orientation():
    clock, model, sensor = sim_rig()
    prompts: list[str] = []

    async def answer(text):
        prompts.append(text)
        return ""

    def turn(R):
        model.R_base_sensor = R

    run_flow(clock, sensor, HandOrientationSource(answer, on_hold=turn))
    for p in CALIBRATION_ORIENTATIONS:
        assert any(p.instruction in q for q in prompts)
    assert len(prompts) == 1 + len(CALIBRATION_ORIENTATIONS)


# ------------------------------------------------------------------------------ CLI


@pytest.fixture
def heavy_profile(tmp_path) -> Path:
    p = tmp_path / "heavy.toml"
    p.write_text(f'name = "heavy"\n[tool]\nstick_mass_kg = {HEAVY_STICK_KG}\n')
    return p


def contact(f, lateral_n=2.0, axial_n=4.0) -> bool:
    return bool(np.hypot(f[0], f[1]) >= lateral_n or abs(f[2]) >= axial_n)


def test_calibrate_sensor_cli_result_stops_the_weight_reading_as_contact(
    heavy_profile, tmp_path, capsys
):
    code = main(
        [
            "calibrate-sensor",
            "--profile",
            str(heavy_profile),
            "--yes",
            "--out",
            str(tmp_path),
            "--rest-s",
            "1",
            "--hold-s",
            "0.5",
        ]
    )
    out, err = capsys.readouterr()
    assert code == 0, err
    path = tmp_path / "SIM00000.toml"
    assert f"calibration written: {path}" in out
    for step in ("step 1", "step 2", "step 3", "step 4"):
        assert step in out
    cal = load_calibration(path)
    # A pose the calibration never saw: stick forward, pitched 20 degrees down, rolled 30.
    R = CALIBRATION_ORIENTATIONS[0].R_base_sensor
    R = rot((0, 1, 0), np.radians(20)) @ R @ rot((0, 0, 1), np.radians(30))
    clock, model, sensor = sim_rig(seed=7)
    model.R_base_sensor = R

    async def main_():
        got = []
        async with sensor:
            async for s in sensor.samples():
                got.append(s)
                if len(got) == 300:
                    break
        return got

    samples = clock.run(main_())
    raw = [(s.fx_n, s.fy_n, s.fz_n) for s in samples]
    comp = [cal.compensate(s, R) for s in samples]
    # Uncompensated, the stick's weight alone reads as a contact on most samples...
    assert sum(contact(f) for f in raw) > 0.9 * len(raw)
    # ...after the calibration it never does, and the mean is within noise of zero.
    assert not any(contact(f) for f in comp)
    assert np.linalg.norm(np.mean(comp, axis=0)) < 0.05


def test_calibrate_sensor_cli_reports_confused_sensor(heavy_profile, tmp_path, capsys):
    code = main(
        [
            "calibrate-sensor",
            "--profile",
            str(heavy_profile),
            "--yes",
            "--out",
            str(tmp_path / "c.toml"),
            "--rest-s",
            "0.5",
            "--hold-s",
            "0.3",
            "--sim-false-offset-n",
            "10",
        ]
    )
    out, _ = capsys.readouterr()
    assert code == 0 and "CONFUSED SENSOR" in out and (tmp_path / "c.toml").is_file()


# On the real clock (the stale-stream check allows 50 ms without a sample): run alone.
@pytest.mark.realtime
def test_calibrate_sensor_by_hand_against_the_daq_emulator(heavy_profile, tmp_path, capsys):
    code = main(
        [
            "calibrate-sensor",
            "--profile",
            str(heavy_profile),
            "--port",
            "sim://optoforce?serial=ISE0A129",
            "--by-hand",
            "--yes",
            "--out",
            str(tmp_path),
            "--rest-s",
            "0.2",
            "--hold-s",
            "0.1",
        ]
    )
    out, err = capsys.readouterr()
    assert code == 0, err
    assert (tmp_path / "ISE0A129.toml").is_file()
    assert "serial ISE0A129" in out and "[--yes]" in out  # the scripted answers


@pytest.mark.parametrize(
    "args, needle",
    [
        (["calibrate-sensor", "--port", "sim://optoforce"], "--by-hand"),
        (["calibrate-sensor", "--profile", "no-such-profile"], "no-such-profile"),
        (["calibrate-sensor", "--port", "/dev/ttyNOPE0", "--by-hand", "--yes"], "/dev/ttyNOPE0"),
        (["calibrate-sensor", "--rest-s", "0"], "rest"),
    ],
)
def test_calibrate_sensor_user_mistakes_exit_2_with_one_line(args, needle, capsys, heavy_profile):
    if "--profile" not in args:
        args = args + ["--profile", str(heavy_profile)]
    code = main(args)
    _, err = capsys.readouterr()
    assert code == 2 and len(err.strip().splitlines()) == 1 and needle in err


def test_calibrate_sensor_without_a_serial_number_needs_an_explicit_file(heavy_profile, capsys):
    from drivers.optoforce.daq_model import DaqModel
    from drivers.optoforce.emulator import PtyEmulator

    with PtyEmulator(DaqModel(answers_serial_request=False)) as emu:
        code = main(
            [
                "calibrate-sensor",
                "--profile",
                str(heavy_profile),
                "--port",
                emu.port,
                "--by-hand",
                "--yes",
            ]
        )
    _, err = capsys.readouterr()
    assert code == 2 and len(err.strip().splitlines()) == 1 and "--out PATH.toml" in err
