"""``hapex jog`` from the command line: the latched stop in a script, the run folder, and a
user's mistake as one line with exit code 2."""

from __future__ import annotations

import csv
import io
import json
import subprocess
from pathlib import Path

import pytest

PROJECT = Path(__file__).resolve().parents[1]
HAPEX = PROJECT / ".venv" / "bin" / "hapex"


def main(argv: list[str]) -> int:
    from hapex.cli.app import main as hapex_main

    return hapex_main(argv)


def jog(tmp_path: Path, script: str, capsys, *extra: str) -> tuple[int, dict, Path]:
    out = tmp_path / "jog-run"
    code = main(["jog", "--fast", "--script", script, "--json", "--out", str(out), *extra])
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    return code, json.loads(captured.out.strip().splitlines()[-1]), out


def test_a_latched_stop_refuses_the_move_until_reset(tmp_path, capsys):
    code, s, _ = jog(tmp_path, "x+ stop x+ reset x+", capsys)
    assert code == 0
    assert s["moves"] == 2
    assert s["refused"] == ["latched"]
    assert s["events"][1] == "STOP latched: 'reset' to move again"
    assert s["events"][2].startswith("refused: stop latched (emergency_stop)")
    assert s["events"][3] == "stop reset"
    first = json.loads(s["events"][0].removeprefix("tip at ").removesuffix(" m"))
    # Two 1 cm steps along +x in all: the refused one did not move the tip.
    assert s["tip_m"][0] - first[0] == pytest.approx(0.01, abs=0.002)
    assert s["tip_m"][1:] == pytest.approx(first[1:], abs=0.002)


def test_a_stop_with_no_reset_refuses_every_later_move(tmp_path, capsys):
    code, s, _ = jog(tmp_path, "stop x+ y- z+", capsys)
    assert code == 0
    assert s["moves"] == 0 and s["refused"] == ["latched"] * 3


def test_a_jog_leaves_its_run_folder(tmp_path, capsys):
    code, s, out = jog(tmp_path, "step=0.02 x+ z-", capsys)
    assert code == 0 and s["moves"] == 2
    assert s["run_dir"] == str(out)
    config = json.loads((out / "config.json").read_text())
    assert config["command"] == "jog" and config["profile"]["name"] == "sim"
    log = (out / "log.txt").read_text()
    assert "jog started; profile sim" in log and "step 2.0 cm" in log
    assert log.strip().endswith("finished")
    with open(out / "forces.csv") as f:
        assert len(list(csv.DictReader(f))) > 30  # 100 Hz over the tare and two moves
    with open(out / "trajectory.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) > 10
    assert float(rows[-1]["tip_x_m"]) - float(rows[0]["tip_x_m"]) == pytest.approx(0.02, abs=0.003)
    saved = json.loads((out / "summary.json").read_text())
    assert saved["moves"] == 2 and saved["stopped"] is None and saved["exit_code"] == 0


@pytest.fixture()
def no_terminal(monkeypatch):
    monkeypatch.setattr("sys.stdin", io.StringIO(""))


ERRORS = [
    (["--fast", "--script", "x+ jump"], "jog: unknown command 'jump'"),
    (["--fast", "--script", "step=0.5"], "jog: step must be in (0, 0.1] m"),
    (["--fast", "--script", "wait=soon"], "jog: bad number in 'wait=soon'"),
    (["--fast"], "--fast is for scripted jogs (--script)"),
    ([], "hapex jog needs a terminal for keys"),
    (["--fast", "--script", "x+", "--profile", "nope"], "unknown profile 'nope'"),
    (["--fast", "--script", "x+", "--world", "atlantis"], "unknown world 'atlantis'"),
    (["--fast", "--script", "x+", "--step", "0"], "--step must be in (0, 0.1] m"),
    (["--fast", "--script", "x+", "--speed", "1"], "--speed must be at most 0.2 m/s"),
    (["--fast", "--script", "x+", "--arm", "kuka"], "unknown arm driver 'kuka'"),
    (["--fast", "--script", "x+", "--out", "/dev/null/x"], "cannot create the run folder"),
]


@pytest.mark.parametrize(("args", "expected"), ERRORS, ids=[" ".join(a) for a, _ in ERRORS])
def test_a_user_mistake_is_one_line_and_exit_2(
    args, expected, tmp_path, monkeypatch, capsys, no_terminal
):
    monkeypatch.chdir(tmp_path)
    code = main(["jog", *args])
    captured = capsys.readouterr()
    assert code == 2, captured.err
    assert "Traceback" not in captured.err
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hapex: ") and expected in lines[0], lines
    assert captured.out == ""
    assert not (tmp_path / "runs").exists()


def test_a_bad_script_through_the_real_command(tmp_path):
    result = subprocess.run(
        [str(HAPEX), "jog", "--fast", "--script", "x+ x++"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    assert result.stderr.startswith("hapex: jog: unknown command 'x++'")
    assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr


def test_keys_on_a_terminal_move_the_tip_and_q_quits(tmp_path):
    """The interactive form on a real pseudo-terminal: the panel, one key press, q."""
    import os
    import pty
    import select
    import time

    out = tmp_path / "keys"
    pid, fd = pty.fork()
    if pid == 0:  # the child: hapex jog on the terminal
        os.chdir(tmp_path)
        os.execv(str(HAPEX), [str(HAPEX), "jog", "--out", str(out)])
    seen = bytearray()
    status: int | None = None

    def read_until(text: bytes, timeout_s: float = 30.0) -> None:
        deadline = time.monotonic() + timeout_s
        while text not in seen:
            assert time.monotonic() < deadline, bytes(seen[-400:])
            ready, _, _ = select.select([fd], [], [], 0.05)
            if ready:
                try:
                    seen.extend(os.read(fd, 65536))
                except OSError:  # the child closed the terminal
                    break

    try:
        read_until(b"q quit")
        os.write(fd, b"w")  # x+ one step
        read_until(b"tip at")
        os.write(fd, b"q")
        read_until(b"run saved in")
        deadline = time.monotonic() + 30
        while status is None:
            done, raw = os.waitpid(pid, os.WNOHANG)
            if done:
                status = raw
                break
            assert time.monotonic() < deadline, "jog did not exit after q"
            time.sleep(0.02)
    finally:
        if status is None:  # the test failed with our child still running
            os.kill(pid, 9)
            os.waitpid(pid, 0)
        os.close(fd)
    assert os.waitstatus_to_exitcode(status) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["moves"] == 1 and summary["exit_code"] == 0
