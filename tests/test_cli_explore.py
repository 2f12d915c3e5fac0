"""``hapex explore`` from the command line: a user's mistake is one line on stderr starting
with ``hapex:``, exit code 2, never a traceback; every run leaves its folder; off a terminal
the live view prints plain progress lines; ``make demo`` runs the 10x10x6 exploration."""

from __future__ import annotations

import csv
import json
import re
import subprocess
from pathlib import Path

import pytest

PROJECT = Path(__file__).resolve().parents[1]
HAPEX = PROJECT / ".venv" / "bin" / "hapex"
ANSI = re.compile(r"\x1b\[")


def main(argv: list[str]) -> int:
    from hapex.cli.app import main as hapex_main

    return hapex_main(argv)


def assert_one_line_user_error(code: int, err: str, expected: str) -> None:
    assert code == 2, err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("hapex: "), err
    assert expected in lines[0], err


@pytest.fixture()
def in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a default run folder would land in runs/ here
    return tmp_path


@pytest.fixture()
def bad_worlds(tmp_path):
    (tmp_path / "corrupt.toml").write_text("[[box]\nmin_m = [0, 0")
    (tmp_path / "wrong.toml").write_text('[[box]]\nmin_m = [0.5, 0.0, 0.0]\nmax_m = "high"\n')
    return tmp_path


@pytest.fixture()
def resumable(tmp_path):
    """Run folders for --resume: one empty, one whose map.json is corrupt."""
    (tmp_path / "empty").mkdir()
    corrupt = tmp_path / "corrupt-map"
    corrupt.mkdir()
    (corrupt / "map.json").write_text('{"format": "hapex-map", "version": 1, "cells": [')
    journal = tmp_path / "corrupt-journal"
    journal.mkdir()
    (journal / "map.journal.jsonl").write_text('{"format": "something-else"}\n')
    return tmp_path


ERRORS = [
    (["--grid", "3x3"], "bad grid '3x3'"),
    (["--grid", "0x3x2"], "every dimension must be at least 1 cell"),
    (["--grid", "axbxc"], "bad grid"),
    (["--profile", "no-such-profile"], "unknown profile 'no-such-profile'"),
    (["--planner", "astar"], "unknown planner 'astar'"),
    (["--world", "atlantis"], "unknown world 'atlantis'"),
    (["--world", "{tmp}/missing.toml"], "world file not found"),
    (["--world", "{tmp}/corrupt.toml"], "is not valid TOML"),
    (["--arm", "kuka"], "unknown arm driver 'kuka'"),
    (["--resume"], "--resume needs --out DIR"),
    (["--resume", "--out", "{tmp}/empty"], "nothing to resume in"),
    (["--resume", "--out", "{tmp}/corrupt-map"], "is not valid JSON"),
    (["--resume", "--out", "{tmp}/corrupt-journal"], "not a hapex journal"),
    (["--out", "/dev/null/x"], "cannot create the run folder /dev/null/x"),
    (["--seed", "many"], "'many' is not a valid integer"),
    (["--seed", "-1"], "--seed must be a non-negative integer"),
    (["--no-such-option"], "No such option"),
    (["--arm", "kinova-usb"], "--fast runs on simulated time"),
]


@pytest.mark.parametrize(("args", "expected"), ERRORS, ids=[" ".join(a) for a, _ in ERRORS])
def test_a_user_mistake_is_one_line_and_exit_2(
    args, expected, in_tmp, bad_worlds, resumable, capsys
):
    argv = ["explore", "--grid", "2x2x1", "--fast", "--json"]
    argv += [a.replace("{tmp}", str(in_tmp)) for a in args]
    code = main(argv)
    captured = capsys.readouterr()
    assert_one_line_user_error(code, captured.err, expected)
    assert captured.out == ""
    assert not (in_tmp / "runs").exists()  # nothing ran
    assert not list(in_tmp.glob("*/config.json"))  # and no run folder was started


def test_a_world_with_a_wrong_value_is_a_user_error(in_tmp, bad_worlds, capsys):
    code = main(["explore", "--grid", "2x2x1", "--fast", "--world", str(in_tmp / "wrong.toml")])
    assert_one_line_user_error(code, capsys.readouterr().err, "wrong.toml")


def test_resume_into_a_run_of_another_grid_is_refused(in_tmp, capsys):
    out = in_tmp / "run"
    assert main(["explore", "--grid", "2x2x1", "--fast", "--json", "--out", str(out)]) == 0
    capsys.readouterr()
    code = main(["explore", "--grid", "3x3x1", "--fast", "--resume", "--out", str(out)])
    assert_one_line_user_error(code, capsys.readouterr().err, "not 3x3x1 cells")


def test_a_second_run_into_the_same_folder_is_refused(in_tmp, capsys):
    out = in_tmp / "run"
    assert main(["explore", "--grid", "2x2x1", "--fast", "--json", "--out", str(out)]) == 0
    capsys.readouterr()
    code = main(["explore", "--grid", "2x2x1", "--fast", "--out", str(out)])
    assert_one_line_user_error(code, capsys.readouterr().err, "already holds a run")


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--grid", "10x10"], "hapex: bad grid '10x10'"),
        (["--out", "/dev/null/x", "--grid", "2x2x1"], "hapex: cannot create the run folder"),
    ],
)
def test_a_user_mistake_through_the_real_command(tmp_path, args, expected):
    result = subprocess.run(
        [str(HAPEX), "explore", "--fast", *args],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert result.stderr.strip().splitlines() == [result.stderr.strip()]
    assert result.stderr.startswith(expected)


def test_a_run_leaves_its_folder_and_prints_plain_progress_off_a_terminal(tmp_path):
    out = tmp_path / "run"
    result = subprocess.run(
        [str(HAPEX), "explore", "--grid", "3x3x2", "--fast", "--json", "--out", str(out)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,  # a hang guard only: ~15 s quiet, over 120 s niced at load 9
    )
    assert result.returncode == 0, result.stderr
    # The live view's plain fallback: progress lines, no escape codes, on stderr: one per
    # layer and per pass with counts; the details (each contact) only in log.txt.
    assert not ANSI.search(result.stderr) and not ANSI.search(result.stdout)
    lines = result.stderr.strip().splitlines()
    assert any(re.fullmatch(r"\[\d+/18\] layer 0 done: .*", ln) for ln in lines), lines
    assert any(re.fullmatch(r"\[\d+/18\] layer 1 done: .*", ln) for ln in lines), lines
    assert any(re.fullmatch(r"\[\d+/18\] pass 1 done: .*occupied \d+.*", ln) for ln in lines)
    assert not any("contact in" in ln for ln in lines), lines
    assert any(re.fullmatch(r"\[18/18\] done after \d pass\(es\): .*", ln) for ln in lines)
    summary = json.loads(result.stdout.strip().splitlines()[-1])
    assert summary["contacts"] >= 1 and summary["cells"]["unknown"] == 0

    # The run folder: everything needed to see what happened and why.
    for name in (
        "config.json",
        "log.txt",
        "forces.csv",
        "trajectory.csv",
        "summary.json",
        "map.json",
        "map.journal.jsonl",
        "map.bt",
        "map.ply",
        "run.rrd",
    ):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    config = json.loads((out / "config.json").read_text())
    assert config["command"] == "explore"
    assert config["profile"]["name"] == "sim"  # the resolved profile, not just its name
    assert config["profile"]["drivers"]["arm"] == "mock"
    assert config["args"]["shape"] == "(3, 3, 2)"
    log = (out / "log.txt").read_text()
    assert "explore started; profile sim" in log and log.strip().endswith("finished")
    assert re.search(r"t=[\d.]+s contact in \(\d, \d, \d\): lateral", log), log
    with open(out / "forces.csv") as f:
        forces = list(csv.DictReader(f))
    assert len(forces) > 100 and set(forces[0]) == {
        "t_s",
        "counter",
        "status",
        "fx_n",
        "fy_n",
        "fz_n",
    }
    assert max(abs(float(r["fz_n"])) for r in forces) > 2.0  # the contacts are in it
    with open(out / "trajectory.csv") as f:
        trajectory = list(csv.DictReader(f))
    assert len(trajectory) > 100 and "q6_rad" in trajectory[0] and "tip_x_m" in trajectory[0]
    # The simulated time is the whole run's: every control step of it (the turns between
    # directions and leaving the grid too) falls within it.
    span_s = float(trajectory[-1]["t_s"]) - float(trajectory[0]["t_s"])
    assert span_s <= summary["sim_time_s"] <= span_s + 1.0, (span_s, summary["sim_time_s"])
    saved = json.loads((out / "summary.json").read_text())
    assert saved["cells"] == summary["cells"] and saved["stopped"] is None


def test_make_demo_creates_the_venv_and_explores_10x10x6_on_the_simulated_rig(tmp_path):
    venv = tmp_path / "fresh-venv"
    result = subprocess.run(
        ["make", "-n", "-C", str(PROJECT), "demo", f"VENV={venv}"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert result.returncode == 0, result.stderr
    steps = [ln.strip() for ln in result.stdout.splitlines() if ln.strip()]
    assert f"python3 -m venv {venv}" in steps
    assert f"{venv}/bin/pip install --quiet -e '.[dev]'" in steps
    demo = [s for s in steps if s.startswith(f"{venv}/bin/hapex ")]
    assert demo == [f"{venv}/bin/hapex explore --grid 10x10x6 --fast"]
    # The default profile is the simulated rig, and the demo's arguments are valid for it.
    from hapex.config import load_profile
    from hapex.core.grid import parse_grid

    assert load_profile("sim").drivers.is_simulated
    assert parse_grid("10x10x6") == (10, 10, 6)
