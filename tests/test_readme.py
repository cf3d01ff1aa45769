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
