"""``hapex sensor stream`` against the DAQ emulator, and its argument errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from drivers.optoforce.daq_model import DaqModel, default_signal
from drivers.optoforce.emulator import PtyEmulator
from drivers.optoforce.scaling import OMD_20_SE_40N_NOMINAL
from hapex.cli.app import main

HAPEX = Path(sys.executable).with_name("hapex")


@pytest.fixture
def emu():
    e = PtyEmulator(DaqModel(serial="ISE0A129"))
    e.start()
    yield e
    e.stop()


def test_stream_json_raw_prints_exactly_what_the_emulator_sent(emu, capsys):
    code = main(
        [
            "sensor",
            "stream",
            "--port",
            emu.port,
            "--count",
            "25",
            "--json",
            "--raw",
            "--rate",
            "1000",
        ]
    )
    out, err = capsys.readouterr()
    assert code == 0
    rows = [json.loads(line) for line in out.splitlines()]
    assert len(rows) == 25
    assert set(rows[0]) == {"t_s", "counter", "status", "fx", "fy", "fz"}
    sent = {f.counter: f.counts for f in emu.sent}
    for r in rows:
        assert (r["fx"], r["fy"], r["fz"]) == sent[r["counter"]]
        assert r["status"] == 0
    assert [r["counter"] for r in rows] == list(range(rows[0]["counter"], rows[0]["counter"] + 25))
    assert rows[0]["t_s"] == 0.0 and all(b["t_s"] >= a["t_s"] for a, b in zip(rows, rows[1:]))
    assert "serial ISE0A129" in err and "1000 Hz" in err and "25 samples" in err


def test_stream_json_newtons_uses_the_sensitivity_report(emu, capsys):
    assert main(["sensor", "stream", "--port", emu.port, "--count", "5", "--json"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    sent = {f.counter: f.counts for f in emu.sent}
    for r in rows:
        expected = OMD_20_SE_40N_NOMINAL.to_newtons(sent[r["counter"]])
        assert (r["fx"], r["fy"], r["fz"]) == pytest.approx(expected, abs=1e-6)


def test_stream_text_mode_names_status_faults(emu, capsys):
    from drivers.optoforce.status import Fault

    emu.model.set_faults(Fault.OVERLOAD_FX)
    assert main(["sensor", "stream", "--port", emu.port, "--count", "3"]) == 0
    header, *lines = capsys.readouterr().out.splitlines()
    assert header.split()[:6] == ["t_s", "counter", "status", "fx", "fy", "fz"]
    assert len(lines) == 3 and all("[overload Fx]" in line for line in lines)


def test_spy_logs_every_byte_in_hex(emu, capsys):
    assert main(["sensor", "stream", "--port", emu.port, "--count", "2", "--spy"]) == 0
    err = capsys.readouterr().err
    assert "TX aa 00 32 03 0a 04 00 00 ed" in err  # the documented 100 Hz / 15 Hz config
    assert "TX ab 00 12 08 00 c5" in err
    # Reads do not align with frames: the acknowledge may share a read with data bytes or be
    # split across reads, so look for it in everything received, in order.
    rx = " ".join(line.split("RX", 1)[1].strip() for line in err.splitlines() if "RX " in line)
    assert "aa 00 50 01 00 00 fb" in rx


def test_subprocess_stream_from_the_simulator_url():
    proc = subprocess.run(
        [
            str(HAPEX),
            "sensor",
            "stream",
            "--port",
            "sim://optoforce?serial=SUBPROC1",
            "--count",
            "5",
            "--json",
            "--raw",
        ],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert proc.returncode == 0, proc.stderr
    rows = [json.loads(line) for line in proc.stdout.splitlines()]
    assert len(rows) == 5
    for r in rows:  # the emulator's deterministic signal, frame by frame
        assert (r["fx"], r["fy"], r["fz"]) == default_signal(r["counter"])
    assert "SUBPROC1" in proc.stderr


@pytest.mark.parametrize(
    "args, needle",
    [
        (["sensor", "stream"], "--port"),
        (["sensor", "stream", "--port", "/dev/ttyNOPE0"], "/dev/ttyNOPE0"),
        (["sensor", "stream", "--port", "sim://optoforce", "--rate", "200"], "rate"),
        (["sensor", "stream", "--port", "sim://optoforce", "--count", "0"], "count"),
        (["sensor", "stream", "--port", "sim://optoforce", "--filter", "7"], "filter"),
        (["sensor", "stream", "--port", "sim://optoforce?bogus=1"], "bogus"),
        (["sensor", "stream", "--port", "sim://optoforce", "--sensitivity", "/nope.toml"], "nope"),
    ],
)
def test_bad_arguments_and_missing_port_exit_2_with_one_line(args, needle, capsys):
    code = main(args)
    out, err = capsys.readouterr()
    assert code == 2
    assert out == ""
    assert len(err.strip().splitlines()) == 1 and needle in err
    assert "Traceback" not in err


def test_subprocess_missing_port_exits_2_with_one_line():
    proc = subprocess.run(
        [str(HAPEX), "sensor", "stream", "--port", "/dev/ttyNOPE0"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "/dev/ttyNOPE0" in proc.stderr


def test_port_vanishing_mid_stream_is_one_line_and_exit_3(emu, capsys):
    import threading

    threading.Timer(0.3, emu.vanish).start()  # the cable is pulled while streaming
    code = main(["sensor", "stream", "--port", emu.port, "--json"])
    out, err = capsys.readouterr()
    assert code == 3
    assert len(out.splitlines()) >= 10  # it was streaming
    last = err.strip().splitlines()[-1]
    assert "device lost" in last and "Traceback" not in err
