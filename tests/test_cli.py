"""The experiment command writes a summary per run (and the animation and plots)."""

import json
import subprocess
import sys

from uaibot_davinci.cli import main


def test_thesis_command_writes_both_runs(tmp_path, capsys):
    assert main(["thesis", "--out", str(tmp_path)]) == 0
    err = capsys.readouterr().err
    assert "step    0" in err and "converged" in err            # progress is shown
    all_rows = json.loads((tmp_path / "all_rows" / "summary.json").read_text())
    free = json.loads((tmp_path / "no_collision_rows" / "summary.json").read_text())
    assert all_rows["status"] == free["status"] == "converged"
    assert all_rows["min_dist_external_m"] >= 0.009            # d_safe kept (within 1 mm)
    assert free["min_dist_external_m"] == 0.0                   # through a wall without rows
    for key in ("steps", "final_position_error_m", "final_axis_error_deg", "rows",
                "build_time_s", "solve_time_s", "min_dist_self_m"):
        assert key in all_rows
    assert set(all_rows["rows"]) == {"min", "mean", "max"}
    assert set(all_rows["build_time_s"]) >= {"mean", "std", "median"}
    for run in ("all_rows", "no_collision_rows"):
        for name in ("animation.html", "plots.html"):
            assert (tmp_path / run / name).stat().st_size > 10_000


def test_command_is_installed_and_rejects_bad_arguments():
    out = subprocess.run([sys.executable, "-m", "uaibot_davinci.cli", "thesis", "--dt", "x"],
                         capture_output=True, text=True)
    assert out.returncode == 2 and "--dt" in out.stderr
