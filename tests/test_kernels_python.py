"""The compiled kernels run as plain Python too (NUMBA_DISABLE_JIT=1), with the same answers.

numba reads NUMBA_DISABLE_JIT when it is first imported, so the Python run happens in a
subprocess; its results are compared with the same pairs run compiled here, and both with
closed forms (two balls, a box and a ball).
"""

import json
import os
import subprocess
import sys

import numpy as np

import uaibot_davinci as ud

# a few pairs: closed forms, a rotated box-cylinder pair, an overlap (and warm starts)
PAIRS = r"""
def pairs():
    t = lambda p, r=np.eye(3): np.block([[r, np.reshape(p, (3, 1))], [np.zeros((1, 3)), 1]])
    c, s = np.cos(0.7), np.sin(0.7)
    rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return ([ud.Ball(np.eye(4), 0.2), ud.Box(np.eye(4), 0.2, 0.2, 0.2),
             ud.Box(t([0.1, -0.2, 0.0], rz), 0.3, 0.1, 0.2), ud.Cylinder(np.eye(4), 0.05, 0.4)],
            [ud.Ball(t([0.3, 0.4, 0.0]), 0.1), ud.Ball(t([0.5, 0.0, 0.0]), 0.1),
             ud.Cylinder(t([0.4, 0.3, 0.25], rz.T), 0.05, 0.3),
             ud.Box(t([0.05, 0.0, 0.1]), 0.1, 0.1, 0.1)])
"""

SCRIPT = r"""
import json
import numpy as np
import numba
assert numba.config.DISABLE_JIT
import uaibot_davinci as ud
from uaibot_davinci.collision import kernels
assert not hasattr(kernels.pair_distance, "py_func")      # a plain Python function
""" + PAIRS + r"""
pa, pb = pairs()
res = ud.distance_pairs(ud.pack(pa), ud.pack(pb))
warm = ud.distance_pairs(ud.pack(pa), ud.pack(pb), warm_a=res.point_a + 1e-3)
one = ud.distance(pa[2], pb[2])
lo, hi = ud.aabb(ud.pack(pa))
proj = ud.project(ud.pack(pa), np.ones((4, 3)))
out = {}
for r, key in ((res, ""), (warm, "w_")):
    for f in ("dist", "point_a", "point_b", "normal", "iterations", "gap", "intersecting"):
        out[key + f] = getattr(r, f).tolist()
out["one"] = [one.distance, one.iterations]
out["lo"], out["hi"], out["proj"] = lo.tolist(), hi.tolist(), proj.tolist()
print(json.dumps(out))
"""


def _pairs():
    ns = {"np": np, "ud": ud}
    exec(PAIRS, ns)
    return ns["pairs"]()


def test_python_run_equals_compiled_run():
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    proc = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    py = json.loads(proc.stdout.strip().splitlines()[-1])

    pa, pb = _pairs()
    res = ud.distance_pairs(ud.pack(pa), ud.pack(pb))
    warm = ud.distance_pairs(ud.pack(pa), ud.pack(pb), warm_a=res.point_a + 1e-3)
    for r, key in ((res, ""), (warm, "w_")):
        assert py[key + "iterations"] == r.iterations.tolist()
        assert py[key + "intersecting"] == r.intersecting.tolist()
        for f in ("dist", "point_a", "point_b", "normal", "gap"):
            np.testing.assert_allclose(py[key + f], getattr(r, f), rtol=0, atol=1e-14)
    one = ud.distance(pa[2], pb[2])
    assert abs(py["one"][0] - one.distance) <= 1e-15 and py["one"][1] == one.iterations
    lo, hi = ud.aabb(ud.pack(pa))
    np.testing.assert_allclose(py["lo"], lo, atol=1e-15)
    np.testing.assert_allclose(py["hi"], hi, atol=1e-15)
    np.testing.assert_allclose(py["proj"], ud.project(ud.pack(pa), np.ones((4, 3))), atol=1e-15)
    # closed forms: two balls 0.5 apart (radii 0.2, 0.1); box face to ball
    assert abs(res.dist[0] - 0.2) <= 1e-12 and abs(res.dist[1] - 0.3) <= 1e-12
    assert res.intersecting[3] and not res.intersecting[:3].any()


CONTROL = r"""
import json
import numba
assert numba.config.DISABLE_JIT
import numpy as np
import uaibot_davinci as ud
from uaibot_davinci.robots import kernels
assert not hasattr(kernels.distance_rows_step, "py_func")  # a plain Python function
s = ud.scenes.thesis()
ctrl = ud.QPController(s.arm, target=s.target, obstacles=s.walls, chest=s.chest)
res = ctrl.run(s.q_start, dt=0.03, max_steps=3)
print(json.dumps({"qdot": res.qdot.tolist(), "dist": res.min_dist_external.tolist(),
                  "rows": res.n_rows.tolist()}))
"""


def test_the_controller_runs_as_plain_python_with_the_same_steps():
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = subprocess.run([sys.executable, "-c", CONTROL], capture_output=True, text=True,
                         env=env, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    py = json.loads(out.stdout.strip().splitlines()[-1])
    s = ud.scenes.thesis()
    res = ud.QPController(s.arm, target=s.target, obstacles=s.walls,
                          chest=s.chest).run(s.q_start, dt=0.03, max_steps=3)
    assert py["rows"] == res.n_rows.tolist()
    np.testing.assert_allclose(py["dist"], res.min_dist_external, atol=1e-12)
    np.testing.assert_allclose(py["qdot"], res.qdot, atol=1e-9)
