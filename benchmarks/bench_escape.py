"""Escape from local minima (issue 21): hard scenes, the bare controller, the planner, OMPL.

Hard scenes of its own: ``scenes.random_thesis(seed)`` walls (moved, turned, rescaled; the
start as in the thesis, clear), a target configuration drawn across the joint range
(prismatic joints over their range, revolute joints within pi of the start, the coupled
joints following), clear of every wall by >= 2 cm and of the chest and itself by d_safe
(one chest pair is 10.85 mm from the tower by design, whatever the configuration), whose straight joint path
from the start passes through a wall (a point of it inside one). The target pose is the
tool's pose there.

For each scene it reports whether ``QPController(...).run(...)`` converges, with
``escape=False`` (the thesis's purely reactive controller) and as it is by default (the
escape on; with ``--verify`` every recorded configuration checked with coal), whether
the planner (``planning.plan`` from the start to the pose, the goal configurations from
inverse kinematics) finds a certified path and how long it took, and OMPL's RRTConnect on
the same problem (the same goal configurations, the same ``PathChecker`` as state validity
checker and as motion validator: OMPL calls the certified edge check), in the same run; and
OMPL as it is used with a state checker alone: the same state check at points of each edge
(its own motion validator, the resolution such that no point of the arm moves more than
d_safe between two checked states), which samples edges rather than certifying them.

With ``--verify`` every edge of every planned path is also checked with coal's exact signed
distances (``bench_safety.CoalReference``: walls, chest, self) at points so close that no
point of the arm moves more than 2 mm between two.

Timings depend on the machine's load; the measurements per plan (distance-engine calls) do
not. Prints numbers, no pass/fail:

    python benchmarks/bench_escape.py [--scenes 39] [--seed0 0] [--budget 1.0] [--verify]
                                      [--no-controller] [--no-ompl]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import uaibot_davinci as ud  # noqa: E402
from uaibot_davinci.planning import PathChecker, plan  # noqa: E402

#: a bound on how far any point of the arm is from any joint's axis, m (--verify)
REACH = 2.5


def hard_scene(seed: int, clear: float = 0.02, tries: int = 200):
    """(scene, q_target) of a hard scene, or None: see the module."""
    scene = ud.scenes.random_thesis(seed, thesis_target_prob=0.0)
    if not ud.scenes.start_is_clear(scene):
        return None
    arm = scene.arm
    ctrl = ud.QPController(arm, target=scene.target, obstacles=scene.walls, chest=scene.chest)
    checker = PathChecker.from_controller(ctrl, margin=0.0)
    space = checker.reset(scene.q_start)
    rng = np.random.default_rng(10_000 + seed)
    x0 = space.reduce(scene.q_start)
    lo, hi = space.sampling_box(x0[None])
    walls = PathChecker(arm, scene.walls, self_collision=False, margin=0.0, mu=0.05)
    walls.reset(scene.q_start)
    s = np.linspace(0.0, 1.0, 201)[:, None]
    for _ in range(tries):
        x = rng.uniform(lo, hi)
        # clear of the walls by `clear`, of the chest and itself by d_safe (one chest pair is
        # 10.85 mm from the tower by design, whatever the configuration)
        if walls.clearance(x) < clear - walls.d_safe or not checker.state_valid(x):
            continue
        # through a wall: some point of the straight path inside one
        inside = min(walls.clearance(xs) for xs in x0 + s * (x - x0)) + walls.d_safe
        if inside < 0.0:
            return scene, space.full(x)
    return None


def verify(scene, path, spacing=1e-3) -> float:
    """Smallest (signed distance - d_safe) of every controlled pair over every edge of
    ``path`` (m, n), with coal (bench_safety's CoalReference: walls, chest, self) at points
    so close that no point of the arm moves more than ``spacing`` m between two."""
    from bench_safety import CoalReference

    ref = CoalReference(scene.arm, scene.walls, scene.chest)
    rev = np.asarray(scene.arm.kernel_arrays.revolute, dtype=bool)
    worst = np.inf
    for q0, q1 in zip(path[:-1], path[1:]):
        dq = np.abs(q1 - q0)
        m = max(2, int(np.ceil(np.sum(np.where(rev, REACH * dq, dq)) / spacing)) + 1)
        s = np.linspace(0.0, 1.0, m)[:, None]
        for k in range(0, m, 256):
            best, _ = ref.min_by_family(q0 + s[k:k + 256] * (q1 - q0))
            worst = min(worst, float(best.min()))
    return worst - 0.01


def run_controller(scene, target, escape: bool = False):
    """``QPController(...).run(...)``, the default public API (``escape``: its default,
    True, or the thesis's purely reactive run): the RunResult."""
    ctrl = ud.QPController(scene.arm, target=target, obstacles=scene.walls, chest=scene.chest,
                           escape=escape)
    return ctrl.run(scene.q_start)


def recorded_margin(scene, res) -> float:
    """Smallest (signed distance - d_safe) over every recorded configuration of the run
    ``res``, with coal's exact distances (walls, chest, self)."""
    from bench_safety import CoalReference

    ref = CoalReference(scene.arm, scene.walls, scene.chest)
    best, _ = ref.min_by_family(res.q)
    return float(best.min()) - 0.01


def step_cost(repeat: int = 5) -> tuple[float, float]:
    """Median controller time per step (build + solve + check, us) of the thesis run with
    the escape on (the default) and off, alternating ``repeat`` times (the thesis never
    stalls, so the two differ only by what the escape costs a step)."""
    th = ud.scenes.thesis()
    out = {True: [], False: []}
    for _ in range(repeat):
        for esc in (True, False):
            r = ud.QPController(th.arm, target=th.target, obstacles=th.walls, chest=th.chest,
                                escape=esc).run(th.q_start)
            out[esc].append(np.median(r.build_time + r.solve_time + r.check_time))
    return 1e6 * float(np.median(out[True])), 1e6 * float(np.median(out[False]))


def ompl_plan(checker, x0, xg, time_budget, step, seed, sampled_edges=None):
    """OMPL's RRTConnect on the checker's space (the same sampling box, range ``step``, the
    checker's state check and its certified edge check as the motion validator):
    (success, seconds in solve, path (m, k) or None); ``ompl_plan.measured``: the
    distance measurements the solve made (the checker's count).

    ``sampled_edges``: a distance, m: OMPL's own motion validator instead (the checker's
    state check at points of each edge, as OMPL is used with a state checker alone), its
    resolution set so that no point of the arm moves more than that between two checked
    states (the bound ``REACH`` |dq|_1 <= REACH sqrt(k) |dq|_2). Sampled edges are not
    certified: ``--verify`` measures the paths it returns."""
    from ompl import base as ob, geometric as og, util as ou

    ou.setLogLevel(ou.LOG_NONE)
    space = checker.space
    k = space.k
    lo, hi = space.sampling_box(np.vstack([x0[None], xg]))
    ss = ob.RealVectorStateSpace(k)
    b = ob.RealVectorBounds(k)
    for i in range(k):
        b.setLow(i, float(lo[i]))
        b.setHigh(i, float(hi[i]))
    ss.setBounds(b)
    si = ob.SpaceInformation(ss)
    si.setStateValidityChecker(lambda st: checker.state_valid(np.array(st[0:k])))

    class Motion(ob.MotionValidator):
        def checkMotion(self, s1, s2, *args):
            return checker.edge_valid(np.array(s1[0:k]), np.array(s2[0:k]))

    if sampled_edges is None:
        mv = Motion(si)
        si.setMotionValidator(mv)
    else:
        extent = float(np.linalg.norm(hi - lo))
        si.setStateValidityCheckingResolution(float(sampled_edges) / (REACH * np.sqrt(k) * extent))
    si.setup()
    pdef = ob.ProblemDefinition(si)

    def state(x):
        st = ss.allocState()
        for i in range(k):
            st[i] = float(x[i])
        return st

    keep = [state(x0)] + [state(g) for g in xg]
    pdef.addStartState(keep[0])
    goal = ob.GoalStates(si)
    for st in keep[1:]:
        goal.addState(st)
    pdef.setGoal(goal)
    planner = og.RRTConnect(si)
    planner.setRange(float(step))
    planner.setProblemDefinition(pdef)
    planner.setup()
    ou.RNG.setSeed(int(seed) + 1)
    m0 = checker.n_measured
    t0 = time.perf_counter()
    solved = planner.solve(float(time_budget))
    dt = time.perf_counter() - t0
    ompl_plan.measured = checker.n_measured - m0
    ok = bool(solved) and pdef.hasExactSolution()
    path = None
    if ok:
        g = pdef.getSolutionPath()
        path = np.array([[g.getState(i)[j] for j in range(k)] for i in range(g.getStateCount())])
    return ok, dt, path


def _ompl_summary(oo: list) -> None:
    """The OMPL columns against ours on the same problems (rows with an OMPL run): (a) the
    same certified edge check as its motion validator, (b) its own sampled edges."""
    def pct(v):
        return f"median {1e3 * np.median(v):6.1f} ms, p95 {1e3 * np.percentile(v, 95):6.1f} ms"

    ours_s = np.array([r[2].time_search for r in oo])
    ours_ss = np.array([r[2].time_search + r[2].time_shortcut for r in oo])
    ours_m = [r[2].checks.get("measured", 0) for r in oo]
    print(f"ours (same problems, goals given): search {pct(ours_s)}; search + shortcut "
          f"{pct(ours_ss)}; measurements per plan (all phases) median {np.median(ours_m):.0f}, "
          f"p95 {np.percentile(ours_m, 95):.0f}")
    for name, ok, t, m in (
            ("(a) OMPL RRTConnect, our certified edge check as motion validator",
             [r[3] for r in oo], np.array([r[4] for r in oo]), [r[8][0] for r in oo]),
            ("(b) OMPL RRTConnect, our state check + its sampled edges (no point moves > "
             "d_safe between checked states; NOT certified)",
             [r[7][0] for r in oo], np.array([r[7][1] for r in oo]), [r[8][1] for r in oo])):
        print(f"{name}: solves {sum(bool(v) for v in ok)} of {len(oo)}; {pct(t)}; "
              f"measurements per solve median {np.median(m):.0f}, p95 "
              f"{np.percentile(m, 95):.0f}; ratio OMPL / ours: medians "
              f"{np.median(t) / np.median(ours_s):.2f} (vs our search), {np.median(t) / np.median(ours_ss):.2f} (vs search + "
              f"shortcut); p95 {np.percentile(t, 95) / np.percentile(ours_ss, 95):.2f} (vs "
              f"search + shortcut)")
    sm = [r[7][2] for r in oo if r[7][2] is not None]
    if sm:
        print(f"(b)'s paths checked with coal: worst distance - d_safe {1e3 * min(sm):+.3f} mm, "
              f"below -0.1 mm: {sum(v < -1e-4 for v in sm)} of {len(sm)}")


def _warm_up(scene, q_goal) -> None:
    """Compile the kernels (numba's first calls) before anything is timed: one plan."""
    target = scene.arm.fkm(q_goal)
    ctrl = ud.QPController(scene.arm, target=target, obstacles=scene.walls, chest=scene.chest)
    plan(PathChecker.from_controller(ctrl), scene.q_start, target, seed=0, time_budget=5.0)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=39)
    ap.add_argument("--seed0", type=int, default=0)
    ap.add_argument("--budget", type=float, default=1.0, help="planning time budget, s")
    ap.add_argument("--no-controller", action="store_true")
    ap.add_argument("--no-ompl", action="store_true")
    ap.add_argument("--lazy", action="store_true",
                    help="the lazy search (edges certified once the trees meet)")
    ap.add_argument("--verify", action="store_true",
                    help="check every planned edge with coal (no point moves > 2 mm between samples)")
    args = ap.parse_args(argv)
    try:
        import ompl  # noqa: F401
        have_ompl = not args.no_ompl
    except ImportError:
        have_ompl = False
        print("OMPL is not installed (pip install ompl): its column is skipped")
    rows = []
    seed = args.seed0
    warm = False
    while len(rows) < args.scenes:
        hs = hard_scene(seed)
        seed += 1
        if hs is None:
            continue
        scene, q_goal = hs
        if not warm:
            _warm_up(scene, q_goal)
            warm = True
        target = scene.arm.fkm(q_goal)
        status, esc = "-", None
        if not args.no_controller:
            status = run_controller(scene, target).status
            t_run = time.perf_counter()
            esc = run_controller(scene, target, escape=True)
            t_run = time.perf_counter() - t_run
            esc_margin = recorded_margin(scene, esc) if args.verify else None
        ctrl = ud.QPController(scene.arm, target=target, obstacles=scene.walls, chest=scene.chest)
        checker = PathChecker.from_controller(ctrl)
        res = plan(checker, scene.q_start, target, seed=seed, time_budget=args.budget,
                   lazy=args.lazy)
        o_ok, o_t, s_ok, s_t, s_margin, o_m, s_m = (None,) * 7
        if have_ompl and res.goals is not None and res.goals.found:
            checker.reset(scene.q_start)
            x0 = checker.space.reduce(scene.q_start)
            o_ok, o_t, _ = ompl_plan(checker, x0, res.goals.x, args.budget, 0.8, seed)
            o_m = ompl_plan.measured
            checker.reset(scene.q_start)
            s_ok, s_t, s_path = ompl_plan(checker, x0, res.goals.x, args.budget, 0.8, seed,
                                          sampled_edges=checker.d_safe)
            s_m = ompl_plan.measured
            if args.verify and s_ok:
                s_margin = verify(scene, checker.space.full(s_path), 2e-3)
        margin = verify(scene, res.path, 2e-3) if args.verify and res.success else None
        rows.append((seed - 1, status, res, o_ok, o_t, margin, esc, (s_ok, s_t, s_margin),
                     (o_m, s_m)))
        if esc is not None:
            print(f"seed {seed - 1:3d}: default run (escape on) {esc.status:14s} after "
                  f"{esc.steps} steps, {len(esc.escapes)} escapes, {t_run:.2f} s"
                  + ("" if esc_margin is None else
                     f"; recorded q min {1e3 * esc_margin:+.3f} mm (coal)")
                  + ("" if esc.status == "converged" else f"; {esc.end_reason}"), flush=True)
            if args.verify:
                rows[-1] += (esc_margin,)
        print(f"seed {seed - 1:3d}: controller {status:14s} planner "
              f"{'ok' if res.success else res.reason:24s} {1e3 * res.time:7.1f} ms "
              f"(goals {1e3 * res.time_goals:5.1f}, search {1e3 * res.time_search:6.1f}, "
              f"shortcut {1e3 * res.time_shortcut:5.1f}) nodes {res.nodes:4d} meas "
              f"{res.checks.get('measured', 0):4d}"
              + ("" if o_ok is None else f"  OMPL {'ok' if o_ok else 'fail'} {1e3 * o_t:7.1f} ms"
                 f" meas {o_m:4d} (sampled edges {'ok' if s_ok else 'fail'} {1e3 * s_t:7.1f} ms"
                 f" meas {s_m:5d})")
              + ("" if margin is None else f"  path min {1e3 * margin:+.3f} mm"), flush=True)
    n = len(rows)
    conv = sum(r[1] == "converged" for r in rows)
    ok = [r for r in rows if r[2].success]
    t = np.array([r[2].time for r in rows])
    ts = np.array([r[2].time_search + r[2].time_shortcut for r in rows])
    stuck = [r for r in rows if r[1] not in ("converged", "-")]
    print(f"{n} hard scenes: bare controller converges on {conv}; planner solves {len(ok)} "
          f"(of the {len(stuck)} the controller does not converge on: "
          f"{sum(r[2].success for r in stuck)}); failures: "
          + ", ".join(f"{r[2].reason} (seed {r[0]})" for r in rows if not r[2].success))
    runs = [r[6] for r in rows if r[6] is not None]
    if runs:
        ok_e = sum(e.status == "converged" for e in runs)
        print(f"default public API QPController(...).run(...): escape=False converges on "
              f"{conv} of {n}, escape on (default) on {ok_e} of {len(runs)}; escapes per run "
              f"median {np.median([len(e.escapes) for e in runs]):.0f} (all "
              f"{sum(len(e.escapes) for e in runs)}); path length per escape median "
              f"{np.median([x.length for e in runs for x in e.escapes if x.success] or [0]):.2f}"
              f"; plan time per escape "
              f"median {1e3 * np.median([x.plan_time for e in runs for x in e.escapes] or [0]):.1f}"
              f" ms; not converged: " + ", ".join(f"seed {r[0]} ({r[6].status}: "
                                                  f"{r[6].end_reason})" for r in rows
                                                  if r[6] is not None and r[6].status != "converged"))
        if args.verify:
            em = [r[9] for r in rows if len(r) > 9]
            print(f"every recorded configuration of the default runs checked with coal: worst "
                  f"distance - d_safe {1e3 * min(em):+.3f} mm; runs below -0.1 mm: "
                  f"{sum(v < -1e-4 for v in em)}")
        on, off = step_cost()
        print(f"thesis step (build + solve + check, median): escape on {on:.1f} us, off "
              f"{off:.1f} us ({100 * (on / off - 1):+.1f} %)")
    meas = [r[2].checks.get("measured", 0) for r in rows]
    print(f"measurements per plan (machine-independent): median {np.median(meas):.0f}, p95 "
          f"{np.percentile(meas, 95):.0f}; states refused by the overlap pre-check median "
          f"{np.median([r[2].checks.get('rejected', 0) for r in rows]):.0f}")
    if args.verify:
        mv = [r[5] for r in rows if r[5] is not None]
        print(f"every planned edge checked with coal (2 mm spacing): worst distance - d_safe "
              f"{1e3 * min(mv):+.3f} mm over {len(mv)} paths; below -0.1 mm: "
              f"{sum(v < -1e-4 for v in mv)}")
    print(f"planner time (goals + search + shortcut): median {1e3 * np.median(t):.1f} ms, "
          f"p95 {1e3 * np.percentile(t, 95):.1f} ms; search + shortcut median "
          f"{1e3 * np.median(ts):.1f} ms; nodes median {np.median([r[2].nodes for r in rows]):.0f}")
    if have_ompl:
        oo = [r for r in rows if r[3] is not None]
        if oo:
            _ompl_summary(oo)

if __name__ == "__main__":
    main()
    sys.stdout.flush()
    os._exit(0)          # (OMPL's bindings report leaked instances at a normal exit)
