"""The ``uaibot-davinci`` command: its files, its output streams, and argparse-style errors."""

import json
import re
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import uaibot_davinci as ud
from uaibot_davinci.cli import json_ready, main


def strict_json(text):
    """json.loads that refuses NaN / Infinity (Python's json accepts them by default)."""
    def bad(name):
        raise ValueError(f"not JSON: {name}")
    return json.loads(text, parse_constant=bad)


def floats(value):
    if isinstance(value, dict):
        return [x for v in value.values() for x in floats(v)]
    if isinstance(value, list):
        return [x for v in value for x in floats(v)]
    return [value] if isinstance(value, float) else []


def installed_script():
    """The console script that ``pip install`` put beside this interpreter."""
    here = Path(sys.executable).parent
    for name in ("uaibot-davinci", "uaibot-davinci.exe"):
        if (here / name).is_file():
            return str(here / name)
    return shutil.which("uaibot-davinci")


def test_thesis_command_writes_both_runs(tmp_path, capsys):
    assert main(["thesis", "--out", str(tmp_path / "new" / "folder")]) == 0
    out, err = capsys.readouterr()
    root = tmp_path / "new" / "folder"
    # progress on stderr, one result line per run on stdout
    assert "step    0" in err and "solver" in err
    lines = out.strip().splitlines()
    assert [ln.split("]")[0] for ln in lines] == ["[all_rows", "[no_collision_rows"]
    assert "step    0" not in out
    all_rows = strict_json((root / "all_rows" / "summary.json").read_text())
    free = strict_json((root / "no_collision_rows" / "summary.json").read_text())
    # the printed distance is the summary's, rounded to 0.1 mm
    assert f"closest wall {all_rows['min_dist_external_m']:.4f} m" in lines[0]
    # wall-clock time against simulated time, and what the error figure is
    assert f"s wall for {all_rows['time_s']:.2f} s simulated" in lines[0]
    assert f"final position error {all_rows['final_position_error_m']:.2e} m (norm)" in lines[0]
    assert re.search(r"closest wall -0\.\d{4} m", lines[1])      # inside a wall: its depth
    assert all_rows["status"] == free["status"] == "converged"
    assert all_rows["min_dist_external_m"] >= 0.009            # d_safe kept (within 1 mm)
    assert free["min_dist_external_m"] < -0.05                  # through a wall without rows
    for key in ("steps", "final_position_error_m", "final_axis_error_deg", "rows",
                "build_time_s", "solve_time_s", "min_dist_self_m", "wall_clock_s"):
        assert key in all_rows
    assert set(all_rows["rows"]) == {"min", "mean", "max"}
    assert set(all_rows["build_time_s"]) >= {"mean", "std", "median"}
    # no float noise: time_s is steps * dt to 6 significant digits
    assert all_rows["time_s"] == float(f"{all_rows['steps'] * 0.03:.6g}")
    for x in floats(all_rows) + floats(free):
        assert x == float(f"{x:.6g}")
    for run in ("all_rows", "no_collision_rows"):
        for name in ("animation.html", "plots.html"):
            assert (root / run / name).stat().st_size > 10_000
            assert str(root / run / name) in out


def test_one_step_and_no_html(tmp_path, capsys):
    assert main(["thesis", "--out", str(tmp_path), "--max-steps", "1", "--no-html",
                 "--quiet", "--dt", "0.001"]) == 0
    out, err = capsys.readouterr()
    s = strict_json((tmp_path / "all_rows" / "summary.json").read_text())
    assert s["status"] == "max_steps" and s["steps"] == 1 and s["time_s"] == 0.001
    assert sorted(p.name for p in (tmp_path / "all_rows").iterdir()) == ["summary.json"]
    assert "max_steps after 1 steps" in out and "step    0" not in err


def test_four_arms_command_says_each_arms_error_and_its_times(tmp_path, capsys):
    assert main(["four-arms", "--out", str(tmp_path), "--max-steps", "3", "--no-html"]) == 0
    out, _ = capsys.readouterr()
    line = out.strip().splitlines()[0]
    summary = strict_json((tmp_path / "arm_rows" / "summary.json").read_text())
    assert line.startswith(f"[arm_rows] {summary['status']} after 3 steps")
    assert "s wall for 0.09 s simulated" in line
    errors = [a["final_position_error_m"] for a in summary["arms"]]
    expected = ", ".join(f"arm {k} " + ("no task" if e is None else f"{e:.2e} m")
                         for k, e in enumerate(errors))
    assert f"final position errors {expected}; " in line
    assert "no task" in line                 # the fourth arm only avoids


def test_json_ready_rounds_and_never_writes_nan():
    raw = {"a": 7.529999999999999, "b": [float("nan"), float("inf"), 1, True, None, "x"],
           "c": {"d": 0.041405499156746024}}
    clean = json_ready(raw)
    assert clean == {"a": 7.53, "b": [None, None, 1, True, None, "x"], "c": {"d": 0.0414055}}
    text = json.dumps(clean, allow_nan=False)
    assert strict_json(text) == clean
    import numpy as np
    assert json_ready(np.float64(1 / 3)) == 0.333333 and type(json_ready(np.int64(3))) is int
    assert json_ready(np.float32(math.nan)) is None


BAD = [
    (["--solver", "nope"], "argument --solver: 'nope' is not an installed QP solver"),
    (["--solver", ""], "argument --solver: '' is not an installed QP solver"),
    (["--dt", "0"], "argument --dt: must be a finite time step > 0 s, got '0'"),
    (["--dt", "-1"], "argument --dt: must be a finite time step > 0 s, got '-1'"),
    (["--dt", "inf"], "argument --dt: must be a finite time step > 0 s, got 'inf'"),
    (["--dt", "nan"], "argument --dt: must be a finite time step > 0 s, got 'nan'"),
    (["--dt", "x"], "argument --dt: must be a number of seconds, got 'x'"),
    (["--max-steps", "0"], "argument --max-steps: must be at least 1 step, got '0'"),
    (["--max-steps", "-5"], "argument --max-steps: must be at least 1 step, got '-5'"),
    (["--max-steps", "2.5"], "argument --max-steps: must be a whole number of steps"),
    (["--bogus"], "unrecognized arguments: --bogus"),
]


@pytest.mark.parametrize("args, message", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_arguments_are_one_line_errors_with_status_2(args, message, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["thesis", "--out", str(tmp_path), *args])
    assert exc.value.code == 2
    out, err = capsys.readouterr()
    assert out == "" and "Traceback" not in err
    lines = err.strip().splitlines()
    # the thesis subcommand's usage, then one error line
    assert lines[0].startswith("usage: uaibot-davinci thesis ")
    assert lines[-1].startswith("uaibot-davinci thesis: error: ") and message in lines[-1]
    assert not any(tmp_path.iterdir())                          # nothing was run or written


def test_an_unwritable_out_is_an_argument_error(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(SystemExit) as exc:
        main(["thesis", "--out", str(blocker / "out")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.strip().splitlines()[-1].startswith(
        f"uaibot-davinci thesis: error: argument --out: cannot write to '{blocker / 'out'}'")


def test_help_is_plain_text(capsys):
    for argv in (["--help"], ["thesis", "--help"]):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 0
        text = capsys.readouterr().out
        assert "``" not in text and "`" not in text and "usage: uaibot-davinci" in text
    assert "--max-steps" in text and "--solver" in text


def test_the_installed_script_runs_and_rejects_bad_arguments(tmp_path):
    script = installed_script()
    assert script is not None, "the uaibot-davinci script is not installed (pip install .)"
    out = subprocess.run([script, "--version"], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == f"uaibot-davinci {ud.__version__}"
    out = subprocess.run([script, "thesis", "--dt", "x"], capture_output=True, text=True)
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert out.stderr.strip().splitlines()[-1] == \
        "uaibot-davinci thesis: error: argument --dt: must be a number of seconds, got 'x'"
    out = subprocess.run([script, "thesis", "--out", str(tmp_path), "--max-steps", "2",
                          "--no-html", "--quiet"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.count("max_steps after 2 steps") == 2
    assert strict_json((tmp_path / "no_collision_rows" / "summary.json").read_text())["steps"] == 2


def test_a_runs_wall_time_leaves_the_kernels_compilation_out(capsys):
    """A first run on a machine compiles the kernels inside the run (seconds to minutes on
    a busy machine): the result line's wall time leaves that out and says it apart, so that
    '108 s wall for 8.1 s simulated' never reads as the controller's speed."""
    import time

    from uaibot_davinci import cli
    from uaibot_davinci.compile_clock import compiling_ended, compiling_started

    def run_that_compiles():
        time.sleep(0.05)
        compiling_started("a_kernel")
        time.sleep(0.3)
        compiling_ended()
        return "res"

    res, wall, comp = cli._timed(run_that_compiles)
    assert res == "res" and 0.3 <= comp < 0.3 + 0.2 and 0.05 <= wall < 0.05 + 0.2
    text = cli._times(wall, {"time_s": 8.1, "compile_s": comp})
    assert re.fullmatch(r"0\.\d\d s wall for 8\.10 s simulated, plus 0\.\d s compiling "
                        r"kernels \(once\)", text)
    assert cli._times(0.07, {"time_s": 8.1, "compile_s": 0.0}) == "0.07 s wall for 8.10 s simulated"
    assert "compiling a_kernel" in capsys.readouterr().err


@pytest.mark.parametrize("argv, hint", [
    (["--out", "out", "thesis"], "uaibot-davinci thesis --out out"),
    (["--quiet", "four-arms"], "uaibot-davinci four-arms --quiet"),
    (["--dt", "0.1"], "uaibot-davinci thesis --dt 0.1")])
def test_an_option_before_the_command_says_where_it_goes(argv, hint, capsys):
    """``uaibot-davinci --out out thesis`` read 'invalid choice: out': the option is named and
    the command line it meant is shown."""
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith(f"uaibot-davinci: error: {argv[0]} is an option of a command")
    assert err.endswith(hint)
