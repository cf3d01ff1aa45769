"""Held-out laparoscopies: random but plausible layouts, every recorded step checked.

Each case draws, from its own seed, a model (thesis or dvrk), a subset of the arms with a
port (the dVRK's [0, 1, 2], [0, 1], [1, 2, 3], ... as well as all four), the patient moved on
the table (its centre up to 5 cm off the default in x and y, 3 cm in z) and rescaled (each
cavity half size x 0.85 .. 1.2), the ports moved on the abdominal wall (the row shifted and
each port jittered), and fixed or moving targets. It builds the scene through the public
API (``ud.scenes.laparoscopy(..., body_centre=, cavity_half=, ports_xy=)``), records
whether the placement succeeds (and why not), runs the cart (``multi_controller().run``) and
checks EVERY recorded step with numbers computed here, not the controller's:

- shaft to port: the point-to-line distance from the port to ``arm.shaft_line(q)``, written
  here (|(o - p) x u| / |u|), must be <= eps + 0.1 mm;
- the body entered only through the ports: every arm primitive (placed from
  ``arm.primitive_arrays(q)``) against every body part, exact distances by coal (the
  independent library, not ``ud``), must be >= d_safe - 0.1 mm, and no primitive of a link
  before the instrument's shaft may meet the cavity's box;
- arm to arm: every pair of primitives of two arms (the cart's by-design exclusions left
  out), coal, must be >= d_safe - 0.1 mm.

Pairs whose bounding spheres are farther apart than 5 cm are not sent to coal (their true
distance is larger than that; the reported worst margins are all below it).

Run:  python benchmarks/bench_laparoscopy.py [--cases N] [--seed S] [--steps K]
      [--model thesis|dvrk] (default 12 cases from seed 0, 120 steps each)
"""

from __future__ import annotations

import argparse
import math
import time

import coal
import numpy as np

import uaibot_davinci as ud
from uaibot_davinci.port_placement import CAVITY_HALF, HOLE_HALF
from uaibot_davinci.scene_laparoscopy import PORT_SPACING, THESIS_BODY_CENTRE, make_cart

TOL = 1e-4                     # the promises' 0.1 mm
FAR = 0.05                     # bounding spheres this far apart are not sent to coal (m)
SUBSETS = {"thesis": [(0, 1, 3), (0, 1), (1, 3), (0, 3)],
           "dvrk": [(0, 1, 2, 3), (0, 1, 2), (0, 1), (1, 2, 3), (0, 3), (1, 2)]}
BOX, CYL = 0, 1


# ------------------------------------------------------------------- the layouts
def default_centre(cart, model, arms):
    """The scene's default body centre (its docstring's rule), from the public FK."""
    if model == "thesis":
        return np.array(THESIS_BODY_CENTRE)
    R = np.array([cart.arms[k].rcm(cart.arms[k].q0)[:3, 3] for k in arms])
    return np.array([R[:, 0].mean(), R[:, 1].mean(), R[:, 2].min()])


def draw_case(rng, carts, model=None):
    """One random layout: the keyword arguments of ``ud.scenes.laparoscopy``."""
    model = model or ("thesis", "dvrk")[int(rng.integers(2))]
    subs = SUBSETS[model]
    arms = subs[int(rng.integers(len(subs)))]
    centre = default_centre(carts[model], model, arms) \
        + rng.uniform([-0.05, -0.05, -0.03], [0.05, 0.05, 0.03])
    half = np.array(CAVITY_HALF) * rng.uniform(0.85, 1.2, 3)
    n, sp = len(arms), PORT_SPACING[model]
    # the default row's slots (a thesis subset keeps its arms' slots in the full row)
    full = len(SUBSETS[model][0]) if model == "thesis" else n
    slots = (np.arange(full) - 0.5 * (full - 1)) * sp
    if model == "thesis":
        T0 = ud.spatial.rotz(0.0)
        order = sorted(SUBSETS[model][0], key=lambda k: float(T0[:3, 1] @ carts[model].arms[k]
                                                               .rcm(carts[model].arms[k].q0)[:3, 3]))
        slots = np.array([slots[order.index(k)] for k in sorted(arms, key=order.index)])
    ys = slots + rng.uniform(-0.012, 0.012, n)
    ys += rng.uniform(-0.03, 0.03)
    xs = rng.uniform(-0.04, 0.04) + rng.uniform(-0.015, 0.015, n)
    half[1] = max(half[1], float(np.abs(ys).max()) + HOLE_HALF + 0.02)
    half[0] = max(half[0], float(np.abs(xs).max()) + HOLE_HALF + 0.02)
    # the ports in the order the arms stand along the body (as the default row)
    T = ud.spatial.rotz(-0.5 * math.pi if model == "dvrk" else 0.0)
    along = sorted(arms, key=lambda k: float(T[:3, 1] @ carts[model].arms[k].rcm(
        carts[model].arms[k].q0)[:3, 3]))
    rank = {k: i for i, k in enumerate(along)}
    xy = np.array([[xs[rank[k]], ys[rank[k]]] for k in arms])
    return dict(model=model, arms=list(arms), body_centre=centre, cavity_half=half,
                ports_xy=xy, moving=bool(rng.integers(2)), seed=int(rng.integers(100)))


# ------------------------------------------------------------------- the checks
def coal_shapes(arm):
    """The arm's primitives as coal shapes (their sizes do not change with q)."""
    pa = arm.primitive_arrays(arm.q0)
    out = []
    for kind, h in zip(pa.kind, pa.half):
        out.append(coal.Box(*(2 * h)) if int(kind) == BOX else coal.Cylinder(h[0], 2 * h[2]))
    radius = np.linalg.norm(pa.half, axis=1)
    radius[pa.kind == CYL] = np.hypot(pa.half[pa.kind == CYL, 0], pa.half[pa.kind == CYL, 2])
    return out, radius, np.asarray(pa.kind)


def obstacle_shapes(parts):
    shapes, tf, pos, rad = [], [], [], []
    for p in parts:
        shapes.append(coal.Box(p.width, p.depth, p.height))
        tf.append(coal.Transform3s(p.htm[:3, :3].copy(), p.htm[:3, 3].copy()))
        pos.append(p.htm[:3, 3])
        rad.append(0.5 * math.sqrt(p.width ** 2 + p.depth ** 2 + p.height ** 2))
    return shapes, tf, np.array(pos), np.array(rad)


def min_distance(sa, ta, pa, ra, sb, tb, pb, rb, skip=None):
    """The smallest coal distance over the pairs of (shapes a) x (shapes b) whose bounding
    spheres come within FAR; np.inf when none does."""
    gap = np.linalg.norm(pa[:, None, :] - pb[None, :, :], axis=2) - ra[:, None] - rb[None, :]
    near = np.argwhere(gap < FAR)
    worst = np.inf
    req = coal.DistanceRequest()
    for i, j in near:
        if skip is not None and skip[i, j]:
            continue
        res = coal.DistanceResult()
        worst = min(worst, coal.distance(sa[i], ta[i], sb[j], tb[j], req, res))
    return worst


def placed(arm, q):
    pa = arm.primitive_arrays(q)
    return [coal.Transform3s(R.copy(), p.copy()) for R, p in zip(pa.rot, pa.pos)], pa.pos.copy()


def skip_matrix(cart, a, b):
    """(ma, mb) True for the primitive pairs the cart excludes by design between arms a, b."""
    A, B = cart.arms[a], cart.arms[b]
    la, ia = np.asarray(A.primitive_link), np.asarray(A.primitive_index_in_link)
    lb, ib = np.asarray(B.primitive_link), np.asarray(B.primitive_index_in_link)
    S = np.zeros((len(la), len(lb)), bool)
    for e in cart.arm_pair_exclusions(a, b):
        ma = (la == e[0]) & (True if e[1] is None else ia == e[1])
        mb = (lb == e[2]) & (True if e[3] is None else ib == e[3])
        S |= ma[:, None] & mb[None, :]
    return S


def check_run(sc, res):
    """Worst margins over every recorded step: (shaft excess over eps m, body margin over
    d_safe m, arm-pair margin over d_safe m, cavity entries by non-instrument links)."""
    cart = sc.cart
    arms = list(cart.arms)
    shapes = [coal_shapes(a) for a in arms]
    body = obstacle_shapes(sc.obstacles)
    cav = obstacle_shapes([sc.body.cavity])
    skips = {(i, j): skip_matrix(cart, i, j) for i in range(len(arms))
             for j in range(i + 1, len(arms))}
    shaft, body_m, pair_m, entries = -np.inf, np.inf, np.inf, 0
    for step in range(len(res.runs[0].q)):
        qs = [np.asarray(r.q[step]) for r in res.runs]
        tf = [placed(a, q) for a, q in zip(arms, qs)]
        for k, arm in enumerate(arms):
            sh, rad, _ = shapes[k]
            if k in sc.ports:
                p, u = arm.shaft_line(qs[k])
                o = sc.ports[k][:3, 3]
                d = np.linalg.norm(np.cross(o - p, u)) / np.linalg.norm(u)
                shaft = max(shaft, d - sc.eps)
            body_m = min(body_m, min_distance(sh, tf[k][0], tf[k][1], rad, *body) - sc.d_safe)
            inst = arm.instrument.shaft_link if arm.instrument is not None else arm.n
            pre = np.asarray(arm.primitive_link) < inst
            if pre.any():
                idx = np.flatnonzero(pre)
                d = min_distance([sh[i] for i in idx], [tf[k][0][i] for i in idx],
                                 tf[k][1][idx], rad[idx], *cav)
                entries += int(d <= 0.0)
        for (i, j), S in skips.items():
            pair_m = min(pair_m, min_distance(shapes[i][0], tf[i][0], tf[i][1], shapes[i][1],
                                              shapes[j][0], tf[j][0], tf[j][1], shapes[j][1],
                                              S) - sc.d_safe)
    return shaft, body_m, pair_m, entries


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", type=int, default=12)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steps", type=int, default=120)
    ap.add_argument("--model", choices=("thesis", "dvrk"), default=None)
    args = ap.parse_args()
    carts = {m: make_cart(m) for m in ("thesis", "dvrk")}
    placed_ok, runs_ok, steps_checked = 0, 0, 0
    worst = [-np.inf, np.inf, np.inf, 0]
    fails = []
    for c in range(args.cases):
        rng = np.random.default_rng([args.seed, c])
        kw = draw_case(rng, carts, args.model)
        label = (f"case {c}: {kw['model']} arms {kw['arms']} centre "
                 f"{np.round(kw['body_centre'], 3).tolist()} half "
                 f"{np.round(kw['cavity_half'], 3).tolist()} moving {kw['moving']}")
        t0 = time.perf_counter()
        try:
            sc = ud.scenes.laparoscopy(**kw)
        except (ValueError, RuntimeError) as exc:
            fails.append(f"{label}\n    placement failed ({type(exc).__name__}): {exc}")
            print(fails[-1], flush=True)
            continue
        tp = time.perf_counter() - t0
        placed_ok += 1
        res = sc.multi_controller().run(sc.q0, max_steps=args.steps)
        shaft, body_m, pair_m, entries = check_run(sc, res)
        steps_checked += len(res.runs[0].q)
        ok = shaft <= TOL and body_m >= -TOL and pair_m >= -TOL and entries == 0
        runs_ok += ok
        worst = [max(worst[0], shaft), min(worst[1], body_m), min(worst[2], pair_m),
                 worst[3] + entries]
        print(f"{label}\n    placed in {tp:.1f} s; {res.steps} steps ({res.status}); shaft - eps "
              f"max {shaft * 1e3:+.4f} mm; body - d_safe min {body_m * 1e3:+.3f} mm; "
              f"arms - d_safe min {pair_m * 1e3:+.3f} mm; cavity entries {entries}; "
              f"{'OK' if ok else 'VIOLATED'}", flush=True)
    print(f"\nplacement succeeded {placed_ok}/{args.cases}; runs keeping every promise "
          f"{runs_ok}/{placed_ok}; steps checked {steps_checked}")
    print(f"worst: shaft - eps {worst[0] * 1e3:+.4f} mm (<= +0.1), body - d_safe "
          f"{worst[1] * 1e3:+.3f} mm (>= -0.1), arms - d_safe {worst[2] * 1e3:+.3f} mm "
          f"(>= -0.1), cavity entries {worst[3]}")
    for f in fails:
        print("FAILED", f)


if __name__ == "__main__":
    main()
