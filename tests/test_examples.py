"""The examples run: every script in a subprocess (into a temporary ``--out``) and the thesis
walkthrough notebook executed with nbclient (kernel ``python3``), once, then exported with
``nbconvert --to html`` and opened in headless chromium with the network blocked. Needs
``nbclient``, ``nbformat``, ``ipykernel``, ``nbconvert`` (the ``test`` extra) and chromium.
"""

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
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
    "06_laparoscopy.py": (["--steps", "200"], ["animation.html", "plots.html", "summary.json"]),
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


@pytest.fixture(scope="module")
def executed_notebook(tmp_path_factory):
    """The walkthrough executed once (about 15 s), for the tests that read its outputs."""
    import nbclient
    import nbformat

    work = tmp_path_factory.mktemp("notebook")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    env = {"PYTHONPATH": _env()["PYTHONPATH"]}              # the kernel inherits it
    old = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        client = nbclient.NotebookClient(nb, timeout=180, kernel_name="python3",
                                         resources={"metadata": {"path": str(work)}})
        client.execute()                                      # raises on any cell error
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    return nb


PLOTLY_MIME = "application/vnd.plotly.v1+json"


def _rich(cell):
    return [o for o in cell.get("outputs", []) if o.output_type in ("execute_result", "display_data")]


def test_notebook_executes(executed_notebook):
    nb = executed_notebook
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    rich = [o for o in outputs if o.output_type in ("execute_result", "display_data")]
    animations = [o for o in rich if "<iframe srcdoc=" in o.get("data", {}).get("text/html", "")]
    plots = [o for o in rich if PLOTLY_MIME in o.get("data", {})]
    assert len(animations) >= 4 and len(plots) >= 7
    # every figure also carries its HTML version (what nbconvert and other viewers keep)
    assert all("text/html" in o.data and "Plotly.newPlot" in o.data["text/html"] for o in plots)


def _chromium_dom(page: Path, work: Path, timeout: float = 120) -> tuple[str, str]:
    """(DOM after the scripts ran, stderr) of ``page`` in headless chromium, with every
    network request failing (a proxy where nothing listens)."""
    exe = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome")
                if shutil.which(n)), None)
    if exe is None:
        pytest.fail("chromium not found: this test needs it (apt-get install -y chromium)")
    profile = tempfile.mkdtemp(prefix="profile-", dir=work)
    args = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
            "--disable-background-networking", "--disable-component-update", "--disable-sync",
            "--disable-extensions", "--proxy-server=127.0.0.1:9",
            "--proxy-bypass-list=<-loopback>", f"--user-data-dir={profile}",
            "--window-size=1100,900", "--virtual-time-budget=15000", "--enable-logging=stderr",
            "--v=0", "--dump-dom", page.resolve().as_uri()]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=timeout)
    shutil.rmtree(profile, ignore_errors=True)
    assert proc.returncode == 0, f"chromium failed: {proc.stderr[-2000:]}"
    return proc.stdout, proc.stderr


#: what require.js does once it has loaded (online): an AMD ``define`` that a library must not
#: call anonymously outside require's own loading
AMD_STUB = ("<script>window.define = function () { throw new Error('anonymous define() "
            "outside require.js'); }; window.define.amd = {};</script>")


def test_notebook_figures_render_in_nbconvert_html_offline(executed_notebook, tmp_path):
    """``jupyter nbconvert --to html`` of the executed notebook: with the network cut (the
    template's require.js and MathJax do not load) every plot cell draws its plotly
    figures, plotly.js is in the page once, and no figure waits for it; the same with an AMD
    loader present (the template's require.js when online)."""
    from nbconvert import HTMLExporter
    from plotly.offline import get_plotlyjs

    nb = executed_notebook
    html, _ = HTMLExporter().from_notebook_node(nb)
    assert html.count(get_plotlyjs()) == 1                    # plotly.js once per page
    assert re.search(r"<script[^>]+src=[^>]*require", html)  # the template asks for require.js
    want = [len([o for o in _rich(c) if PLOTLY_MIME in o.get("data", {})]) for c in nb.cells]
    assert sum(want) >= 7 and sum(n > 0 for n in want) >= 6
    offline = tmp_path / "walkthrough.html"
    offline.write_text(html, encoding="utf-8")
    amd = tmp_path / "walkthrough_amd.html"
    amd.write_text(html.replace("<head>", "<head>" + AMD_STUB, 1), encoding="utf-8")
    for page in (offline, amd):
        dom, err = _chromium_dom(page, tmp_path)
        cells = re.split(r'<div class="jp-Cell jp-', dom)[1:]
        assert len(cells) == len(nb.cells), "the exported page lost or added cells"
        for i, (cell, n) in enumerate(zip(cells, want)):
            drawn = len(re.findall(r'class="[^"]*\bjs-plotly-plot\b', cell))
            assert drawn == n, f"{page.name}, cell {i}: {drawn} plotly figures drawn, {n} expected"
            if n:
                assert "main-svg" in cell and 'data-ud-drawn="1"' in cell
        assert not re.search(r'id="ud-nb-[0-9a-f]+-note"', dom)   # no figure left waiting
        uncaught = [line for line in err.splitlines() if "Uncaught" in line]
        assert not uncaught, f"{page.name}: {uncaught[:3]}"


def test_notebook_formulas_render_offline(executed_notebook, tmp_path):
    """The walkthrough's formulas are text (Unicode and HTML sub/superscripts), not TeX for
    MathJax: in the nbconvert HTML opened offline they are in the DOM as rendered text, and no
    markdown cell holds a $...$ formula or a TeX command left for MathJax."""
    from nbconvert import HTMLExporter

    nb = executed_notebook
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            assert not re.search(r"\$[^$\n]+\$|\\(theta|alpha|partial|dot|Psi|mu|le)\b", cell.source), \
                cell.source[:200]
    html, _ = HTMLExporter().from_notebook_node(nb)
    page = tmp_path / "formulas.html"
    page.write_text(html, encoding="utf-8")
    dom, _ = _chromium_dom(page, tmp_path)
    for text in ("T<sub>i</sub> = R<sub>z</sub>(θ<sub>i</sub>)", "J<sub>Ψ</sub> = ∂Ψ / ∂q",
                 "W q̇ ≤ w", "x magenta, y green, z blue"):
        assert text in dom, text


def test_notebook_dh_frames_ride_on_the_arm(executed_notebook):
    """The DH-frames animation: one frame per joint of arm 1, big enough to see (0.1 m), and
    those from the swept joint q5 on move with the arm (their poses change over the frames)
    while those before it stay."""
    import html as html_lib

    from uaibot_davinci.render import body_poses, load_scene_data

    pages = [html_lib.unescape(m.group(1)) for c in executed_notebook.cells if c.cell_type == "code"
             for o in _rich(c) for m in [re.search(r'srcdoc="(.*?)"', o.get("data", {}).get("text/html", ""), re.S)]
             if m]
    (data,) = [d for d in map(load_scene_data, pages) if d["title"].startswith("DH frames")]
    frames = [i for i, b in enumerate(data["bodies"]) if b["r"] == "frame"]
    assert len(frames) == 9 and all(data["bodies"][i]["s"][0] >= 0.1 for i in frames)
    moves = [np.ptp(body_poses(data, i)[:, :3, :], axis=0).max() > 1e-3 for i in frames]
    assert moves == [False] * 4 + [True] * 5, moves
