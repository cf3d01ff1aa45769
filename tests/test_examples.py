"""The examples run: every script in a subprocess (into a temporary ``--out``) and the thesis
walkthrough notebook executed with nbclient (kernel ``python3``). Needs ``nbclient``,
``nbformat`` and ``ipykernel``.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
NOTEBOOK = EXAMPLES / "thesis_walkthrough.ipynb"

#: script -> (extra arguments, files it must write)
SCRIPTS = {
    "01_kinematics.py": ([], ["kinematics.html", "kinematics.json"]),
    "02_distances.py": ([], ["distances.html", "distances.json"]),
    "03_reach.py": ([], ["animation.html", "plots.html", "summary.json"]),
    "04_comparison.py": ([], ["table.md", "comparison.html", "animation_all_rows.html",
                              "animation_no_collision_rows.html", "comparison.json"]),
    "05_cspace_maps.py": (["--grid", "24"], ["map_q5_q6.html", "maps.html",
                                             "map_chest_q2_q3.html", "maps.json"]),
}


def _env() -> dict:
    """The environment with this checkout first on PYTHONPATH (works without installing)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + [p for p in [env.get("PYTHONPATH")] if p])
    return env


def _run(args, cwd):
    proc = subprocess.run([sys.executable, *args], cwd=cwd, env=_env(), capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, f"{args} failed:\n{proc.stdout}\n{proc.stderr}"
    return proc


def test_every_example_script_is_tested():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(SCRIPTS)


@pytest.fixture(scope="module")
def ran(tmp_path_factory):
    """Run each script once (lazily) into its own temporary --out; name -> (folder, stdout)."""
    done: dict = {}

    def run(script):
        if script not in done:
            tmp = tmp_path_factory.mktemp(script.removesuffix(".py"))
            out = tmp / "result"
            proc = _run([str(EXAMPLES / script), "--out", str(out), *SCRIPTS[script][0]], cwd=tmp)
            done[script] = (out, proc.stdout)
        return done[script]
    return run


@pytest.mark.parametrize("script", sorted(SCRIPTS))
def test_script_runs_and_writes_its_outputs(script, ran):
    out, stdout = ran(script)
    assert stdout.strip(), "the example prints what it computed"
    for name in SCRIPTS[script][1]:
        path = out / name
        assert path.is_file() and path.stat().st_size > 0, f"{script} did not write {name}"
        text = path.read_text(encoding="utf-8")
        if name.endswith(".html"):
            assert text.rstrip().endswith("</html>")
        elif name.endswith(".json"):
            json.loads(text)


def test_results_of_the_examples_make_sense(ran):
    """The thesis's qualitative results, read back from what the scripts wrote."""
    out, stdout = ran("04_comparison.py")
    runs = {r["label"]: r for r in json.loads((out / "comparison.json").read_text())["runs"]}
    all_rows, free = runs["all"], runs["joint limits + passive only"]
    assert all_rows["status"] == free["status"] == "converged"
    assert all_rows["min_wall_dist_true_m"] >= 0.01 - 1e-3      # d_safe kept
    assert free["min_wall_dist_true_m"] < -0.05                   # through a wall (its depth)
    assert all_rows["build_mean_s"] > free["build_mean_s"]
    assert free["rows_min"] == free["rows_max"] < all_rows["rows_min"]
    assert "| all | converged |" in stdout                        # the table is printed
    maps = json.loads((ran("05_cspace_maps.py")[0] / "maps.json").read_text())
    assert len(maps["maps"]) == 10                                # every pair of q2..q6
    assert any(m["collision_fraction"] > 0 for m in maps["maps"])


def test_default_output_folder(tmp_path):
    _run([str(EXAMPLES / "01_kinematics.py")], cwd=tmp_path)
    assert (tmp_path / "out" / "examples" / "01_kinematics" / "kinematics.html").is_file()


def test_committed_notebook_has_no_outputs():
    import nbformat

    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(nb)
    assert nb.metadata["kernelspec"]["name"] == "python3"
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(c.outputs == [] and c.execution_count is None for c in code)
    assert sum(c.cell_type == "markdown" for c in nb.cells) >= 8


def test_notebook_executes(tmp_path, monkeypatch):
    import nbclient
    import nbformat

    monkeypatch.setenv("PYTHONPATH", _env()["PYTHONPATH"])     # the kernel inherits it
    nb = nbformat.read(NOTEBOOK, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=180, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()                                          # raises on any cell error
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    rich = [o for o in outputs if o.output_type in ("execute_result", "display_data")]
    animations = [o for o in rich if "<iframe srcdoc=" in o.get("data", {}).get("text/html", "")]
    plots = [o for o in rich if "application/vnd.plotly.v1+json" in o.get("data", {})
             or "plotly" in o.get("data", {}).get("text/html", "")]
    assert len(animations) >= 4 and len(plots) >= 5
