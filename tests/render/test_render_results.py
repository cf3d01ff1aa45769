"""The rendering layer reads control results by their fields: no import of the controller."""

import ast
from pathlib import Path
from types import SimpleNamespace as NS

import numpy as np

import uaibot_davinci as ud
from uaibot_davinci.control import controller
from uaibot_davinci.render import results

RENDER = Path(ud.__file__).parent / "render"


def imported_modules(path: Path) -> set[str]:
    """Every module a file imports, at its top or inside functions, made absolute."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = "uaibot_davinci.render" if node.level else ""
            for _ in range(max(0, node.level - 1)):
                base = base.rsplit(".", 1)[0]
            mod = ".".join(p for p in (base, node.module or "") if p)
            out |= {mod} | {f"{mod}.{a.name}" for a in node.names}
    return out


def test_render_imports_no_control_module():
    files = sorted(RENDER.glob("*.py"))
    assert len(files) >= 10
    for f in files:
        bad = {m for m in imported_modules(f) if m.startswith("uaibot_davinci.control")}
        assert not bad, f"{f.name} imports {bad}"
    # the check sees a relative import of control where there is one
    probe = RENDER.parent / "control" / "multi.py"
    assert any(m.startswith("uaibot_davinci") for m in imported_modules(probe))


def test_pose_errors_read_as_the_controller_reads_them():
    rng = np.random.default_rng(5)
    T = 7
    recorded = NS(task_errors={"reach:position_m": rng.uniform(0, 0.1, T),
                               **{f"reach:{a}_axis_deg": rng.uniform(0, 9, T) for a in "xyz"}})
    thesis_r = NS(r=np.hstack([rng.normal(0, 0.05, (T, 3)), rng.uniform(0, 0.02, (T, 3))]))
    position_only = NS(r=rng.normal(0, 0.05, (T, 3)))
    for res in (recorded, thesis_r, position_only, NS()):
        ours, theirs = results.pose_error_series(res), controller.pose_error_series(res)
        for a, b in zip(ours, theirs):
            assert (a is None) == (b is None)
            if a is not None:
                np.testing.assert_array_equal(a, b)
    # and against the closed forms: |r[:3]| and the largest axis angle arccos(1 - r[3:6])
    pos, ang = results.pose_error_series(thesis_r)
    np.testing.assert_allclose(pos, np.sqrt((thesis_r.r[:, :3] ** 2).sum(axis=1)), rtol=1e-14)
    np.testing.assert_allclose(np.cos(np.radians(ang)), 1 - thesis_r.r[:, 3:6].max(axis=1),
                               rtol=1e-12)
    pos, ang = results.pose_error_series(recorded)
    np.testing.assert_array_equal(ang, np.max([recorded.task_errors[f"reach:{a}_axis_deg"]
                                               for a in "xyz"], axis=0))


def test_task_error_columns():
    T = 4
    err, pose = results.task_error(NS(r=np.ones((T, 2))), T)      # another task: |r|, NaN
    assert not pose and np.allclose(err[:, 0], np.sqrt(2)) and np.isnan(err[:, 1]).all()
    err, pose = results.task_error(NS(), T)
    assert not pose and np.isnan(err).all()
    assert isinstance(NS(arm=1, t=2, q=3), results.ArmRun)
    assert isinstance(NS(runs=[]), results.MultiRun) and not isinstance(NS(), results.ArmRun)
