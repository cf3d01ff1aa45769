"""A mink (MuJoCo differential IK) baseline on the thesis scene, for per-step time ratios.

The da Vinci arm the thesis drives (arms[1] of ``uaibot_davinci/robots/data/davinci_si.json``)
is turned into an MJCF model straight from the data file: one body per joint, whose frame is
the DH frame *before* that joint, carrying the joint (hinge or slide about its local z) and
the primitives of the link that joint moves; the walls and the chest are static geoms of the
worldbody. mink 1.3.0 then solves the same kind of problem our ``QPController`` solves: reach
the thesis target pose, keep 0.01 m from every wall / chest box (and from the arm itself),
respect the joint limits and the parallelogram couplings, one QP per 0.03 s step, up to 790.

Gains are converted to mink's per-step convention (mink's QP variable is the step
displacement dq = v dt, ours is the velocity qdot), so that the closed loops are comparable:

* task: ours qdot = -K r with K = 2 /s  ->  FrameTask gain = K dt = 0.06;
* joint limits: ours xi = 1 /s          ->  ConfigurationLimit gain = xi dt = 0.03;
* couplings: ours sigma = 0.2 /s, hard equalities  ->  MJCF ``<equality><joint>`` regulated
  as a *hard* constraint through ``solve_ik(constraints=[EqualityConstraintTask])``,
  gain = sigma dt;
* collisions: ours d' >= -eta (d - d_safe), eta = 0.5 /s, i.e. per step
  dd >= -eta dt (d - d_safe). mink's CollisionAvoidanceLimit bounds the per-step approach by
  gain (d - d_min) / dt (its bound divides by dt although the variable is already a
  displacement), so the matching gain is eta dt^2 = 4.5e-4 (``collision_gain="matched"``);
  mink's default 0.85 would allow ~28x the gap per step.

Pairs: every arm geom against every wall geom and every chest geom (minus the model's
``chest_excluded``), minimum distance 0.01 m, detection distance 0.5 m; self pairs between
links two or more apart (what both our ``SelfPairs`` and mink's parent/child filter give),
detection 0.25 m. mink drops pairs between the worldbody and the first moving body (the
"parent-child" rule), which would silently remove link 0 against the walls; the pair list is
set explicitly afterwards so the pair set equals ours (see ``_set_pairs``).

Usage: python benchmarks/mink_baseline.py [--repeat 3] [--no-self] [--upstream]
API:   from mink_baseline import mink_step_times  (with benchmarks/ on sys.path)
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

DATA = Path(__file__).resolve().parents[1] / "uaibot_davinci" / "robots" / "data" / "davinci_si.json"
ARM_INDEX = 1
DT = 0.03
MAX_STEPS = 790
D_SAFE = 0.01
MU = 0.5
MU_AUTO = 0.25
K, ETA, XI, SIGMA, DAMPING = 2.0, 0.5, 1.0, 0.2, 1e-3
POS_TOL, ANG_TOL = 5e-4, np.deg2rad(5.0)

# the thesis scene (uaibot_davinci/scenes.py, thesis()): used only when the package does not
# import; when it does, the scene is taken from it and compared with these numbers
_WALLS = (("wall1", (-0.3, 0.5, 0.8), 0.05, 0.2, 1.4),
          ("wall2", (-0.3, 1.1, 0.8), 0.05, 0.2, 1.4),
          ("wall3", (-0.9, 0.75, 0.8), 0.05, 0.6, 0.2),
          ("wall4", (-0.2, 0.75, 0.8), 0.05, 0.6, 0.5),
          ("wall5", (0.5, 0.8, 0.8), 0.05, 0.8, 0.2))


# --- small spatial helpers (own code) -------------------------------------------------------

def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1.0]])


def _rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _tr(x, y, z):
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def _quat(R):
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=np.float64).ravel())
    return q


def _f(v):
    return " ".join(repr(float(x)) for x in np.ravel(v))


# --- the model from the data file -----------------------------------------------------------

@dataclass
class ArmData:
    """arms[ARM_INDEX] of the data file, as arrays."""

    types: str
    theta: np.ndarray
    d: np.ndarray
    alpha: np.ndarray
    a: np.ndarray
    base: np.ndarray          # htm @ htm_base_0
    n_eef: np.ndarray
    limits: np.ndarray        # (n, 2)
    links: list               # per link: list of primitive dicts
    couplings: list
    chest_excluded: list
    chest: list               # chest primitives with world htm
    n: int = field(init=False)

    def __post_init__(self):
        self.n = len(self.types)

    def dh(self, i, qi=0.0):
        th, d = self.theta[i], self.d[i]
        if self.types[i] == "R":
            th = th + qi
        else:
            d = d + qi
        return _rz(th) @ _tr(0, 0, d) @ _rx(self.alpha[i]) @ _tr(self.a[i], 0, 0)

    def frames(self, q):
        """world_T_dh[i] for i = 0..n-1 (own standard-DH forward kinematics)."""
        T, out = self.base.copy(), []
        for i in range(self.n):
            T = T @ self.dh(i, q[i])
            out.append(T)
        return out

    def fkm(self, q):
        return self.frames(q)[-1] @ self.n_eef


def load_arm(path=DATA, index=ARM_INDEX) -> ArmData:
    d = json.loads(Path(path).read_text())
    arm = d["arms"][index]
    chest_T = np.array(d["chest"]["htm"])
    chest = [dict(p, htm=chest_T @ np.array(p["htm"])) for p in d["chest"]["primitives"]]
    dh = arm["dh"]
    return ArmData(types=arm["joint_types"], theta=np.array(dh["theta"]), d=np.array(dh["d"]),
                   alpha=np.array(dh["alpha"]), a=np.array(dh["a"]),
                   base=np.array(arm["htm"]) @ np.array(arm["htm_base_0"]),
                   n_eef=np.array(arm["htm_n_eef"]), limits=np.array(arm["joint_limits"]),
                   links=[lk["primitives"] for lk in arm["links"]], couplings=arm["couplings"],
                   chest_excluded=[tuple(x) for x in arm.get("chest_excluded", [])], chest=chest)


@dataclass
class SceneData:
    walls: list        # (name, htm (4,4), width, depth, height)
    target: np.ndarray
    q_start: np.ndarray
    source: str


def thesis_scene(arm: ArmData) -> SceneData:
    """The thesis scene, from ``uaibot_davinci.scenes.thesis()`` when the package imports,
    else rebuilt from the thesis numbers (both give the same values)."""
    walls = [(nm, _tr(*c) @ _ry(-np.pi / 2), w, dp, h) for nm, c, w, dp, h in _WALLS]
    target = _tr(-0.5, 0.7, 0.7) @ _rx(np.deg2rad(130)) @ _rz(np.deg2rad(-100)) @ _rz(np.deg2rad(-12))
    q = np.zeros(arm.n)
    q[3:8] = np.deg2rad([-179.0, -90.0, -120.0, -110.0, 0.0])
    try:
        import uaibot_davinci as ud
        sc = ud.scenes.thesis()
        w2 = [(getattr(b, "name", f"wall{i + 1}"), np.asarray(b.htm, float), b.width, b.depth,
               b.height) for i, b in enumerate(sc.walls)]
        assert np.allclose(np.asarray(sc.target), target, atol=1e-12)
        assert np.allclose(np.asarray(sc.q_start), q, atol=1e-12)
        return SceneData(w2, np.asarray(sc.target, float), np.asarray(sc.q_start, float),
                         "uaibot_davinci.scenes.thesis()")
    except Exception as e:  # noqa: BLE001 - the package may be mid-rewrite
        return SceneData(walls, target, q, f"built-in thesis numbers ({type(e).__name__})")


def _geom_xml(name, prim, T, group, rgba):
    R, p = T[:3, :3], T[:3, 3]
    if prim["type"] == "box":
        size = (prim["width"] / 2, prim["depth"] / 2, prim["height"] / 2)
        kind = "box"
    elif prim["type"] == "cylinder":
        size = (prim["radius"], prim["height"] / 2)
        kind = "cylinder"
    else:
        raise ValueError(f"primitive type {prim['type']!r} not handled")
    return (f'<geom name="{name}" type="{kind}" size="{_f(size)}" pos="{_f(p)}" '
            f'quat="{_f(_quat(R))}" group="{group}" rgba="{rgba}"/>')


def build_mjcf(arm: ArmData, scene: SceneData) -> tuple[str, dict]:
    """MJCF text and a dict of names: arm geoms per link, wall geoms, chest geoms.

    Body k's frame is world_T_dh[k-1] (the base for k = 0) moved by joint k; joint k is at its
    origin about its z axis, so body k's frame *after* the joint times T_k(q=0) is
    world_T_dh[k] (Rz(q) commutes with Rz(theta), Tz(q) with Rz(theta) Tz(d)). Link k's
    primitives (relative to world_T_dh[k]) therefore sit in body k at T_k(0) @ prim.htm, and
    body k+1 sits at T_k(0) in body k. The end-effector site is in body n-1 at
    T_{n-1}(0) @ htm_n_eef.
    """
    names = {"links": [], "walls": [], "chest": []}
    lines = ['<mujoco model="davinci_arm1_thesis">', '<compiler angle="radian"/>',
             '<option timestep="0.03"/>', "<worldbody>"]
    for nm, T, w, dp, h in scene.walls:
        g = f"wall_{nm}"
        names["walls"].append(g)
        lines.append(_geom_xml(g, {"type": "box", "width": w, "depth": dp, "height": h}, T, 1,
                               "0.8 0.4 0.2 0.5"))
    for j, p in enumerate(arm.chest):
        g = f"chest_{p.get('name', j)}"
        names["chest"].append(g)
        lines.append(_geom_xml(g, p, p["htm"], 1, "0.5 0.5 0.5 0.5"))
    close = 0
    for k in range(arm.n):
        rel = arm.base if k == 0 else arm.dh(k - 1, 0.0)
        lines.append(f'<body name="b{k}" pos="{_f(rel[:3, 3])}" quat="{_f(_quat(rel[:3, :3]))}">')
        close += 1
        lo, hi = arm.limits[k]
        kind = "hinge" if arm.types[k] == "R" else "slide"
        # a tiny inertial so the model compiles; it plays no part in kinematics
        lines.append('<inertial pos="0 0 0" mass="0.1" diaginertia="1e-3 1e-3 1e-3"/>')
        lines.append(f'<joint name="q{k}" type="{kind}" axis="0 0 1" limited="true" '
                     f'range="{_f((lo, hi))}"/>')
        Tk0 = arm.dh(k, 0.0)
        link = []
        for j, p in enumerate(arm.links[k]):
            g = f"l{k}_{j}"
            link.append(g)
            lines.append(_geom_xml(g, p, Tk0 @ np.array(p["htm"]), 0, "0.2 0.5 0.9 1"))
        names["links"].append(link)
        if k == arm.n - 1:
            E = Tk0 @ arm.n_eef
            lines.append(f'<site name="eef" pos="{_f(E[:3, 3])}" quat="{_f(_quat(E[:3, :3]))}" '
                         'size="0.01"/>')
    lines += ["</body>"] * close + ["</worldbody>"]
    if arm.couplings:
        lines.append("<equality>")
        for c in arm.couplings:
            f, l, r = c["follower"], c["leader"], c["ratio"]
            off = scene.q_start[f] - r * scene.q_start[l]  # the offset at the run's start
            lines.append(f'<joint name="couple{f}_{l}" joint1="q{f}" joint2="q{l}" '
                         f'polycoef="{_f((off, r, 0, 0, 0))}"/>')
        lines.append("</equality>")
    lines.append("</mujoco>")
    return "\n".join(lines), names


def build_model(arm=None, scene=None):
    arm = arm or load_arm()
    scene = scene or thesis_scene(arm)
    xml, names = build_mjcf(arm, scene)
    model = mujoco.MjModel.from_xml_string(xml)
    return model, names, arm, scene


# --- checks ---------------------------------------------------------------------------------

def _set_q(model, data, q):
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)


def _pose(data, kind, idx):
    T = np.eye(4)
    if kind == "site":
        T[:3, :3], T[:3, 3] = data.site_xmat[idx].reshape(3, 3), data.site_xpos[idx]
    else:
        T[:3, :3], T[:3, 3] = data.geom_xmat[idx].reshape(3, 3), data.geom_xpos[idx]
    return T


def fk_check(model, names, arm, n_random=20, seed=0) -> dict:
    """Max |difference| of the eef site and of every arm geom's pose, mujoco vs DH, over
    random q in the joint limits (revolute limits clipped to +-pi for sampling); also vs the
    package's ``arm.fkm`` / ``arm.primitives`` when it imports."""
    rng = np.random.default_rng(seed)
    lim = np.clip(arm.limits, -np.pi, np.pi)
    data = mujoco.MjData(model)
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "eef")
    try:
        import uaibot_davinci as ud
        pkg_arm = ud.scenes.thesis().arm
    except Exception:  # noqa: BLE001
        pkg_arm = None
    out = {"eef_vs_dh": 0.0, "geoms_vs_dh": 0.0, "eef_vs_pkg": None, "geoms_vs_pkg": None,
           "n_q": n_random}
    for _ in range(n_random):
        q = rng.uniform(lim[:, 0], lim[:, 1])
        _set_q(model, data, q)
        F = arm.frames(q)
        out["eef_vs_dh"] = max(out["eef_vs_dh"], np.abs(_pose(data, "site", sid) - arm.fkm(q)).max())
        want = []
        for k, link in enumerate(names["links"]):
            for j, g in enumerate(link):
                gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g)
                T = F[k] @ np.array(arm.links[k][j]["htm"])
                want.append(T)
                out["geoms_vs_dh"] = max(out["geoms_vs_dh"], np.abs(_pose(data, "geom", gid) - T).max())
        if pkg_arm is not None:
            try:
                e = np.abs(_pose(data, "site", sid) - np.asarray(pkg_arm.fkm(q))).max()
                out["eef_vs_pkg"] = max(out["eef_vs_pkg"] or 0.0, e)
                prims = [pr for link in pkg_arm.primitives(q) for pr in link]
                gids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g)
                        for link in names["links"] for g in link]
                assert len(prims) == len(gids)
                e = max(np.abs(_pose(data, "geom", gid) - np.asarray(p.htm)).max()
                        for gid, p in zip(gids, prims))
                out["geoms_vs_pkg"] = max(out["geoms_vs_pkg"] or 0.0, e)
            except Exception as ex:  # noqa: BLE001
                out["pkg_error"] = f"{type(ex).__name__}: {ex}"
                pkg_arm = None
    return out


# --- the mink controller --------------------------------------------------------------------

def _gid(model, name):
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)


def external_pairs(model, names, arm) -> list[tuple[int, int]]:
    """(arm geom, wall/chest geom) id pairs: all walls, the chest minus ``chest_excluded``."""
    pairs = []
    # chest_excluded: (link, primitive or None, chest primitive or None) (robots.exclusions)
    excl = {(e[0], e[1], e[2] if len(e) > 2 else None) for e in arm.chest_excluded}
    for k, link in enumerate(names["links"]):
        for i, g in enumerate(link):
            a = _gid(model, g)
            pairs += [(a, _gid(model, w)) for w in names["walls"]]
            for j, c in enumerate(names["chest"]):
                if excl & {(k, p, o) for p in (None, i) for o in (None, j)}:
                    continue
                pairs.append((a, _gid(model, c)))
    return sorted((min(p), max(p)) for p in pairs)


def _set_pairs(limit, model, pairs):
    """Give a CollisionAvoidanceLimit an explicit pair list (mink 1.3.0 attributes)."""
    limit.geom_id_pairs = list(pairs)
    limit.max_num_contacts = len(pairs)
    limit._init_broadphase(model)


def make_problem(model, names, arm, scene, self_collision=True, collision_gain="matched"):
    import mink

    cg = ETA * DT * DT if collision_gain == "matched" else float(collision_gain)
    task = mink.FrameTask("eef", "site", position_cost=1.0, orientation_cost=1.0, gain=K * DT)
    task.set_target(mink.SE3.from_matrix(scene.target))
    arm_geoms = [g for link in names["links"] for g in link]
    ext = mink.CollisionAvoidanceLimit(
        model, [(arm_geoms, names["walls"] + names["chest"])], gain=cg,
        minimum_distance_from_collisions=D_SAFE, collision_detection_distance=MU)
    mink_kept = len(ext.geom_id_pairs)
    pairs = external_pairs(model, names, arm)
    _set_pairs(ext, model, pairs)
    limits = [mink.ConfigurationLimit(model, gain=XI * DT), ext]
    n_self = 0
    if self_collision:
        slf = mink.CollisionAvoidanceLimit(
            model, [(arm_geoms, arm_geoms)], gain=cg, minimum_distance_from_collisions=D_SAFE,
            collision_detection_distance=MU_AUTO)
        n_self = len(slf.geom_id_pairs)
        limits.append(slf)
    constraints = []
    if model.neq:
        constraints.append(mink.EqualityConstraintTask(model, cost=1.0, gain=SIGMA * DT))
    info = {"n_collision_pairs": len(pairs) + n_self, "n_external_pairs": len(pairs),
            "n_external_pairs_mink_filter": mink_kept, "n_self_pairs": n_self,
            "collision_gain": cg}
    return task, limits, constraints, info


def _errors(T, target):
    pos = float(np.linalg.norm(T[:3, 3] - target[:3, 3]))
    cosang = np.clip(np.sum(T[:3, :3] * target[:3, :3], axis=0), -1, 1)  # axis-by-axis dots
    return pos, float(np.max(np.arccos(cosang))), float(np.max(np.abs(T[:3, 3] - target[:3, 3])))


def min_distance(model, data, pairs, distmax=10.0):
    fromto = np.empty(6)
    return min(mujoco.mj_geomDistance(model, data, a, b, distmax, fromto) for a, b in pairs)


def run_mink(model, names, arm, scene, self_collision=True, collision_gain="matched",
             max_steps=MAX_STEPS, solver="daqp"):
    """One run from the thesis start. Returns per-step times and how it ended."""
    import mink

    task, limits, constraints, info = make_problem(model, names, arm, scene, self_collision,
                                                   collision_gain)
    conf = mink.Configuration(model, scene.q_start.copy())
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "eef")
    ext_pairs = external_pairs(model, names, arm)
    wall_ids = {_gid(model, w) for w in names["walls"]}
    wall_pairs = [p for p in ext_pairs if p[0] in wall_ids or p[1] in wall_ids]
    times, qs, min_wall = [], [conf.q.copy()], np.inf
    status = "max_steps"
    for _ in range(max_steps):
        t = time.perf_counter()
        v = mink.solve_ik(conf, [task], DT, solver, damping=DAMPING, limits=limits,
                          constraints=constraints)
        conf.integrate_inplace(v, DT)
        times.append(time.perf_counter() - t)
        qs.append(conf.q.copy())
        min_wall = min(min_wall, min_distance(model, conf.data, wall_pairs))
        _, ang, pmax = _errors(_pose(conf.data, "site", sid), scene.target)
        if pmax < POS_TOL and ang < ANG_TOL:
            status = "converged"
            break
    pos, ang, _ = _errors(_pose(conf.data, "site", sid), scene.target)
    qs = np.array(qs)
    coup = [np.abs((qs[:, c["follower"]] - c["ratio"] * qs[:, c["leader"]])
                   - (qs[0, c["follower"]] - c["ratio"] * qs[0, c["leader"]])).max()
            for c in arm.couplings]
    return dict(info, times=np.array(times), steps=len(times), status=status,
                final_pos_err_m=pos, final_ang_err_deg=float(np.rad2deg(ang)),
                min_wall_dist_m=float(min_wall),
                min_ext_dist_end_m=float(min_distance(model, conf.data, ext_pairs)),
                max_coupling_err=float(max(coup) if coup else 0.0), q=qs)


def mink_step_times(repeat=3, self_collision=True, collision_gain="matched",
                    return_runs=False) -> dict:
    """Median per-step time of mink (solve_ik + integrate_inplace) over ``repeat`` thesis runs.

    Keys: median_step_s (over every step of every run), median_step_s_per_run, steps, status,
    final_pos_err_m, final_ang_err_deg, min_wall_dist_m (closest any arm geom came to a wall
    over the run, mj_geomDistance), n_collision_pairs (external + self), n_external_pairs,
    n_self_pairs, max_coupling_err, collision_gain, mink_version.
    """
    import importlib.metadata as md

    model, names, arm, scene = build_model()
    runs = [run_mink(model, names, arm, scene, self_collision, collision_gain)
            for _ in range(repeat)]
    last = runs[-1]
    out = {k: v for k, v in last.items() if k not in ("times", "q")}
    out["median_step_s"] = float(np.median(np.concatenate([r["times"] for r in runs])))
    out["median_step_s_per_run"] = [float(np.median(r["times"])) for r in runs]
    out["mink_version"] = md.version("mink")
    out["scene_source"] = scene.source
    if return_runs:
        out["runs"] = runs
    return out


def step_breakdown(model, names, arm, scene, self_collision=True, steps=MAX_STEPS,
                   collision_gain="matched") -> dict:
    """Median time of each part of a mink step along one run (the parts solve_ik calls, timed
    one by one, so their sum is a little above a whole step)."""
    import mink
    import qpsolvers

    task, limits, constraints, _ = make_problem(model, names, arm, scene, self_collision,
                                                collision_gain)
    conf = mink.Configuration(model, scene.q_start.copy())
    labels = ["fk (update)", "frame task", "joint limits", "wall+chest pairs"]
    labels += ["self pairs"] * self_collision + ["couplings"] * bool(constraints) + ["QP daqp"]
    parts = {k: [] for k in labels}
    for _ in range(steps):
        ts = [time.perf_counter()]
        conf.update()
        ts.append(time.perf_counter())
        task.compute_qp_residual(conf)
        ts.append(time.perf_counter())
        for lim in limits:
            lim.compute_qp_inequalities(conf, DT)
            ts.append(time.perf_counter())
        for c in constraints:
            c.compute_jacobian(conf)
            c.compute_error(conf)
            ts.append(time.perf_counter())
        prob = mink.build_ik(conf, [task], DT, DAMPING, limits, constraints)
        t = time.perf_counter()
        x = qpsolvers.solve_problem(prob, solver="daqp").x
        ts += [t, time.perf_counter()]
        dts = list(np.diff(ts[:-2])) + [ts[-1] - ts[-2]]
        for k, v in zip(labels, dts):
            parts[k].append(v)
        conf.integrate_inplace(x / DT, DT)
        _, ang, pmax = _errors(_pose(conf.data, "site", mujoco.mj_name2id(
            model, mujoco.mjtObj.mjOBJ_SITE, "eef")), scene.target)
        if pmax < POS_TOL and ang < ANG_TOL:
            break
    return {k: float(np.median(v)) for k, v in parts.items()}


# --- optional: upstream uaibot 1.2.7's C++ distances on mink's configurations --------------

def upstream_distance_times(q_traj, samples=40):
    """Median time of upstream's per-step distances (compute_dist per wall/chest box, max_dist
    0.5, plus compute_dist_auto, max_dist 0.25, mode c++) on configurations of a trajectory,
    like benchmarks/bench_control.py's ``_upstream`` (which adds a cvxopt solve)."""
    import uaibot as ub

    arm_data = load_arm()
    scene = thesis_scene(arm_data)
    robot = ub.Robot.create_davinci()
    arm_u = robot.list_of_objects[ARM_INDEX]
    obstacles = [ub.Box(htm=np.matrix(T), width=w, depth=d, height=h)
                 for _, T, w, d, h in scene.walls]
    obstacles += [ub.Box(htm=np.matrix(p["htm"]), width=p["width"], depth=p["depth"],
                         height=p["height"]) for p in arm_data.chest]
    times = []
    for q in q_traj[:: max(1, len(q_traj) // samples)]:
        qm = np.matrix(q).reshape(-1, 1)
        t = time.perf_counter()
        for o in obstacles:
            arm_u.compute_dist(o, q=qm, max_dist=MU, mode="c++")
        arm_u.compute_dist_auto(q=qm, max_dist=MU_AUTO, mode="c++")
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-self", action="store_true", help="no self-collision pairs")
    ap.add_argument("--collision-gain", default="matched",
                    help='"matched" (eta dt^2, default) or a number, e.g. 0.85 (mink default)')
    ap.add_argument("--upstream", action="store_true",
                    help="also time upstream uaibot's C++ distances (pip install uaibot==1.2.7)")
    args = ap.parse_args()
    model, names, arm, scene = build_model()
    print(f"model from {DATA.name} arms[{ARM_INDEX}] ({arm.types}); scene: {scene.source}")
    print(f"MJCF: nq={model.nq} nbody={model.nbody} ngeom={model.ngeom} neq={model.neq}")
    chk = fk_check(model, names, arm)
    line = (f"FK check over {chk['n_q']} random q: eef site vs own DH {chk['eef_vs_dh']:.1e}, "
            f"arm geoms vs DH {chk['geoms_vs_dh']:.1e}")
    if chk["geoms_vs_pkg"] is not None:
        line += (f"; vs uaibot_davinci arm.fkm {chk['eef_vs_pkg']:.1e}, "
                 f"arm.primitives {chk['geoms_vs_pkg']:.1e}")
    elif "pkg_error" in chk:
        line += f"; package comparison failed: {chk['pkg_error']}"
    print(line)
    ok = chk["eef_vs_dh"] < 1e-9 and chk["geoms_vs_dh"] < 1e-9
    print("FK check", "passed (< 1e-9)" if ok else "FAILED")
    cg = args.collision_gain if args.collision_gain == "matched" else float(args.collision_gain)
    res = mink_step_times(args.repeat, self_collision=not args.no_self, collision_gain=cg,
                          return_runs=True)
    print(f"mink {res['mink_version']} solve_ik(daqp) + integrate_inplace, dt {DT}, "
          f"collision gain {res['collision_gain']:.2e}"
          f"{' (= eta dt^2)' if cg == 'matched' else ''}, pairs: "
          f"{res['n_external_pairs']} external + {res['n_self_pairs']} self "
          f"(mink's own pair filter would give {res['n_external_pairs_mink_filter']} external: "
          "it drops link 0 against the worldbody and knows no chest_excluded)")
    print(f"  median step {res['median_step_s'] * 1e6:.0f} us over {args.repeat} runs "
          f"(per run: {', '.join(f'{t * 1e6:.0f}' for t in res['median_step_s_per_run'])} us)")
    print(f"  {res['status']} after {res['steps']} steps: position error "
          f"{res['final_pos_err_m'] * 1e3:.2f} mm, worst axis {res['final_ang_err_deg']:.2f} deg, "
          f"closest wall over the run {res['min_wall_dist_m']:.4f} m, "
          f"coupling drift {res['max_coupling_err']:.1e} rad")
    parts = step_breakdown(model, names, arm, scene, self_collision=not args.no_self,
                           collision_gain=cg)
    print("  median per part, us: " + ", ".join(f"{k} {v * 1e6:.0f}" for k, v in parts.items()))
    if args.upstream:
        try:
            t_up = upstream_distance_times(res["runs"][-1]["q"])
            print(f"upstream uaibot C++ distances on mink's configurations: "
                  f"{t_up * 1e3:.2f} ms per step ({t_up / res['median_step_s']:.1f}x a whole "
                  "mink step)")
        except ImportError:
            print("upstream uaibot not installed: no C++ distance timing")

if __name__ == "__main__":
    main()
