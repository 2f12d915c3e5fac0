"""``hapex doctor``: what hardware this machine has, what the profile needs, and what to fix.

It reports the serial ports with their USB ids (04d8:000a is an OptoForce DAQ), whether the
Kinova SDK loads and which arms it sees, the resolved profile, and the calibration files. Each
problem comes with its likely cause and a fix. Exit code 0 when everything the profile needs is
there (a simulated profile needs nothing), 2 when something it needs is missing.

The checks are plain functions of what was found (ports, the SDK probe, the sysfs and /dev
trees, the user), so tests feed them. They live by concern in doctor_sensor (the sensor's port),
doctor_arm (the Kinova SDK), doctor_access (device permissions) and doctor_findings.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from dataclasses import fields
from enum import Enum
from pathlib import Path
from typing import TextIO

import typer

from hapex.cli.doctor_access import (
    Host,
    UserIdentity,
    check_arm_usb,
    check_daq_ttys,
    check_port_in_use,
)
from hapex.cli.doctor_arm import KinovaProbe, check_kinova, probe_kinova
from hapex.cli.doctor_files import check_calibration, check_files, check_sensitivity
from hapex.cli.doctor_findings import Finding, Status
from hapex.cli.doctor_realtime import check_realtime
from hapex.cli.doctor_sensor import (
    SerialPort,
    check_can_sensor,
    check_serial_sensor,
    list_serial_ports,
)
from hapex.config import (
    DEFAULT_PROFILE,
    ArmDriver,
    Profile,
    SensorDriver,
    load_profile,
)

__all__ = [
    "Finding",
    "Host",
    "KinovaProbe",
    "SerialPort",
    "Status",
    "UserIdentity",
    "check_calibration",
    "check_can_sensor",
    "check_files",
    "check_kinova",
    "check_sensitivity",
    "check_serial_sensor",
    "diagnose",
    "run_doctor",
]


def above_known_free_note(profile: Profile) -> str:
    """What the explorer takes as known free outside the grid (``[grid] above_known_free``)."""
    if profile.grid.above_known_free:
        return (
            "above_known_free=true: the space over the grid is taken as known free; "
            "top-row cells may be probed from above"
        )
    return (
        "above_known_free=false: only the space in front of the grid is known free; "
        "a top-row cell no probe from inside reaches stays blocked"
    )


def check_profile(profile: Profile) -> list[Finding]:
    d = profile.drivers
    where = f" ({profile.source})" if profile.source else ""
    if d.is_simulated:
        text = f"profile {profile.name}{where}: the simulated rig, no hardware needed"
    else:
        sensor = d.sensor.value
        if d.sensor is SensorDriver.OPTOFORCE_SERIAL:
            sensor += f" on {d.sensor_port or '(no port)'}"
        elif d.sensor is SensorDriver.OPTOFORCE_CAN:
            sensor += f" on {d.can_interface}:{d.can_channel}"
        serial = f" serial {d.arm_serial}" if d.arm_serial else ""
        text = f"profile {profile.name}{where}: arm {d.arm.value}{serial}, sensor {sensor}"
    values = {f.name: getattr(d, f.name) for f in fields(d)}
    drivers = " ".join(f"{k}={v.value if isinstance(v, Enum) else v!r}" for k, v in values.items())
    from hapex.profile_limits import advisories

    check = f"hapex profile check {profile.source or profile.name}"
    return [
        Finding("profile", Status.INFO, f"{text}; world {profile.world}"),
        Finding("profile", Status.INFO, f"  [drivers] {drivers}"),
        Finding("profile", Status.INFO, f"  [grid] {above_known_free_note(profile)}"),
        *(
            Finding("profile", Status.WARNING, note, "", f"`{check}` suggests a ready pose")
            for note in advisories(profile)
        ),
    ]


def diagnose(
    profile: Profile,
    ports: Sequence[SerialPort],
    probe: KinovaProbe,
    calibration_dir: Path | None = None,
    host: Host | None = None,
) -> list[Finding]:
    host = host or Host()
    who = host.who
    d = profile.drivers
    serial_daq = d.sensor is SensorDriver.OPTOFORCE_SERIAL
    return [
        *check_profile(profile),
        *check_serial_sensor(profile, ports, who),
        *(
            check_port_in_use(Path(d.sensor_port), host)
            if serial_daq and d.sensor_port and "://" not in d.sensor_port
            else []
        ),
        *check_daq_ttys(serial_daq, host.sysfs_root, host.dev_root, who, d.sensor_port),
        *check_kinova(profile, probe),
        *check_arm_usb(
            d.arm is ArmDriver.KINOVA_USB,
            host.sysfs_root,
            host.dev_root,
            who,
            sdk_sees_arm=bool(probe.arms),
        ),
        *check_calibration(profile, ports, calibration_dir),
        *check_sensitivity(profile, calibration_dir),
        *check_realtime(profile),
        *check_files(calibration_dir),
    ]


def exit_code(findings: Sequence[Finding]) -> int:
    return 2 if any(f.status is Status.PROBLEM for f in findings) else 0


_MARK = {Status.OK: "ok  ", Status.INFO: "    ", Status.WARNING: "warn", Status.PROBLEM: "FAIL"}


def render(
    profile: Profile, ports: Sequence[SerialPort], findings: Sequence[Finding], out: TextIO
) -> None:
    def show(f: Finding) -> None:
        print(f"{_MARK[f.status]}  {f.summary}", file=out)
        if f.status in (Status.PROBLEM, Status.WARNING):
            if f.cause:
                print(f"      cause: {f.cause}", file=out)
            if f.fix:
                first, *more = f.fix.splitlines()
                print(f"      fix:   {first}", file=out)
                for line in more:
                    print(f"             {line}", file=out)

    for f in findings:
        if f.topic == "profile":
            show(f)
    print("Serial ports:", file=out)
    for p in ports:
        print(f"      {p.describe()}", file=out)
    if not ports:
        print("      none", file=out)
    for f in findings:
        if f.topic != "profile":
            show(f)
    problems = [f for f in findings if f.status is Status.PROBLEM]
    if problems:
        print(
            f"{len(problems)} problem(s): profile {profile.name} needs hardware that is not "
            "ready: " + "; ".join(f.summary for f in problems),
            file=out,
        )
    elif profile.drivers.is_simulated:
        hardware = any(p.is_optoforce for p in ports) or any(
            f.topic == "arm" and f.summary.startswith("Kinova arm:") for f in findings
        )
        found = (
            "Hardware found (above), none needed"
            if hardware
            else "No hardware found (no OptoForce DAQ, no Kinova arm), none needed"
        )
        print(f"{found}: profile {profile.name} runs on the simulated rig.", file=out)
    else:
        print(f"Ready: everything profile {profile.name} needs is there.", file=out)


def run_doctor(
    profile_name: str = DEFAULT_PROFILE,
    out: TextIO | None = None,
    ports: Callable[[], list[SerialPort]] = list_serial_ports,
    kinova: Callable[[], KinovaProbe] = probe_kinova,
    calibration_dir: Path | None = None,
    host: Host | None = None,
) -> int:
    """Diagnose for ``profile_name``, print the report, return the exit code (0 or 2)."""
    profile = load_profile(profile_name)
    found_ports = ports()
    findings = diagnose(profile, found_ports, kinova(), calibration_dir, host)
    render(profile, found_ports, findings, out or sys.stdout)
    return exit_code(findings)


def register(app: typer.Typer) -> None:
    @app.command("doctor")
    def doctor(
        profile: str = typer.Option(
            DEFAULT_PROFILE, "--profile", "-p", help="Profile name (profiles/NAME.toml) or path."
        ),
    ) -> int:
        """Check what a profile needs: ports, Kinova SDK and arms, permissions, calibration."""
        code = run_doctor(profile)
        if code:
            raise typer.Exit(code)
        return 0
