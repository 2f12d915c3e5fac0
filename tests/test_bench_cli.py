"""``hapex bench coverage``: JSON fields, defaults, user mistakes."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from hapex.cli.app import main
from hapex.cli.bench import THESIS_GRID, bench_app, thesis_figure, thesis_setups


def run_json(capsys, *args):
    code = main(["bench", "coverage", "--json", *args])
    out = capsys.readouterr().out
    assert code == 0
    return json.loads(out.strip().splitlines()[-1])


def test_json_has_one_object_per_planner_world_and_trial(capsys):
    runs = run_json(capsys, "--grid", "4x3x2", "--planner", "sweep", "--planner", "compact",
                    "--world", "empty", "--trials", "2", "--seed", "5")  # fmt: skip
    assert [(r["planner"], r["seed"]) for r in runs] == [("sweep", 5), ("compact", 5),
                                                         ("compact", 6)]  # fmt: skip
    r = runs[0]
    assert r["grid"] == "4x3x2" and r["world"] == "empty" and r["cell_size_m"] == 0.1
    assert r["origin_m"] == pytest.approx([0.5, -0.2, 0.1])
    assert r["grid_path_m"] == pytest.approx(2.3) == pytest.approx(r["lower_bound_m"])
    assert (r["moves"], r["bumps"], r["transits"]) == (23, 0, 0)
    assert r["cells"]["free"] == 24 and r["cells"]["unknown"] == 0


def test_default_is_the_thesis_table_6_1():
    setups = thesis_setups(THESIS_GRID)
    assert [(s.name, s.grid.shape) for s in setups] == [("2D", (10, 10, 1)), ("3D", (10, 10, 5))]
    assert setups[0].grid.origin_m == pytest.approx((0.6, -0.5, 0.1))  # the layer d = 1
    assert thesis_figure("compact", "3D", "thesis-benchmark") == 56.3
    assert thesis_figure("neural", "2D", "empty") == 11.1
    assert thesis_figure("sweep", "2D", "empty") is None


def test_thesis_2d_benchmark_through_the_command(capsys):
    runs = run_json(capsys, "--grid", "10x10x1", "--start-layer", "1", "--planner", "sweep",
                    "--world", "thesis-benchmark")  # fmt: skip
    (r,) = runs
    assert r["origin_m"] == pytest.approx([0.6, -0.5, 0.1])
    assert r["cells"] == {"unknown": 0, "free": 77, "occupied": 21, "out_of_reach": 0,
                          "blocked": 2}  # fmt: skip
    assert r["lower_bound_m"] == pytest.approx(9.7)
    assert r["bumps"] == 21


def test_table_output_has_a_row_per_planner(capsys):
    assert main(["bench", "coverage", "--grid", "3x3x1", "--world", "empty"]) == 0
    out = capsys.readouterr().out
    rows = {line.split()[2]: line.split() for line in out.splitlines() if "3x3x1" in line}
    assert set(rows) == {"compact", "neural", "random", "sweep"}
    assert rows["sweep"][4] == "0.80" and rows["sweep"][-3:] == ["+0.0%", "0", "0"]
    assert "bound m" in out


@pytest.mark.parametrize(
    "args, message",
    [
        (["--planner", "astar"], "unknown planner 'astar'"),
        (["--world", "atlantis"], "unknown world 'atlantis'"),
        (["--grid", "10x10"], "bad grid"),
        (["--trials", "0"], "--trials"),
        (["--start-layer", "1"], "--start-layer needs --grid"),
        (["--profile", "nosuch"], "unknown profile"),
    ],
)
def test_user_mistakes_are_one_line_and_exit_2(capsys, args, message):
    assert main(["bench", "coverage", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_the_sub_app_is_importable_for_more_benchmarks():
    names = [c.name for c in bench_app.registered_commands]
    assert "coverage" in names


def test_through_the_installed_command():
    exe = Path(sys.executable).parent / "hapex"
    out = subprocess.run(
        [str(exe), "bench", "coverage", "--grid", "3x3x2", "--planner", "sweep", "--json"],
        capture_output=True, text=True, timeout=60, check=True,
    )  # fmt: skip
    runs = json.loads(out.stdout.strip().splitlines()[-1])
    assert [r["world"] for r in runs] == ["empty", "thesis-benchmark"]
    assert runs[0]["grid_path_m"] == pytest.approx(1.7)


def test_random_worlds_option_adds_seeded_worlds(capsys):
    runs = run_json(capsys, "--grid", "4x4x2", "--planner", "sweep", "--world", "empty",
                    "--random-worlds", "3", "--seed", "10")  # fmt: skip
    assert [r["world"] for r in runs] == ["empty", "random-10", "random-11", "random-12"]
    for r in runs:
        assert r["cells"]["unknown"] == 0
        assert r["grid_path_m"] >= r["lower_bound_m"] - 1e-9


def test_bench_daq_refuses_a_free_time_that_is_not_positive(capsys):
    assert main(["bench", "daq", "--free-s", "0"]) == 2
    assert "hapex: --free-s must be positive" in capsys.readouterr().err


def test_bench_probe_tells_a_wrong_answer_from_none() -> None:
    from hapex.cli.bench_probe import check, wrong

    floor, box = None, 0.0869
    side = {"elevation_m": -0.0906, "reason": "contact"}  # a side contact over bare floor
    assert wrong(side, floor, 0.01) and not check(side, floor, 0.01)
    none = {"elevation_m": None, "reason": "unconfirmed_contact"}
    assert not wrong(none, floor, 0.01) and not check(none, floor, 0.01)
    assert not wrong(none, box, 0.01)
    through = {"elevation_m": None, "reason": "no_contact_above_grid_bottom"}
    assert wrong(through, box, 0.01) and check(through, floor, 0.01)
    top = {"elevation_m": 0.0856, "reason": "contact"}
    assert check(top, box, 0.01) and not wrong(top, box, 0.01)
    assert wrong(top, box + 0.02, 0.01)
