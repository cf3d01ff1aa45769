"""README's tour of the API runs as written (a newcomer copies it into a notebook)."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_readme_tour_runs(tmp_path, monkeypatch):
    text = (ROOT / "README.md").read_text()
    tour = text[text.index("## A tour of the API"):]
    code = re.search(r"```python\n(.*?)```", tour, re.S).group(1)
    monkeypatch.chdir(tmp_path)                     # it writes reach.html and plots.html
    namespace: dict = {}
    exec(compile(code, "README.md (tour)", "exec"), namespace)
    assert (tmp_path / "reach.html").stat().st_size > 1e5
    assert (tmp_path / "plots.html").stat().st_size > 1e5
    assert namespace["res"].status == "converged"
    assert namespace["mres"].steps > 0


def test_the_readme_quick_start_runs_and_says_what_it_shows(tmp_path, monkeypatch):
    """The first block of README, as written: the thesis run converges in the steps and with
    the closest wall its comment says, and the page is written."""
    text = (ROOT / "README.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(code, "README.md (quick start)", "exec"), namespace)
    res = namespace["res"]
    assert res.status == "converged" and res.steps == 270
    assert round(float(res.min_dist_by_family["external"].min()) * 1000) == 41
    assert (tmp_path / "reach.html").stat().st_size > 1e5
