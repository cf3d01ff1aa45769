"""Safety of the QP controller on random thesis-like scenes (issue 11), checked against coal.

For every scene of ``scenes.random_thesis(seed)`` whose start is clear
(``scenes.start_is_clear``), and every dt, runs

    ud.QPController(arm, target=..., obstacles=walls, chest=chest).run(q_start, dt=dt)

with the guarantee on (the default) and off (``guarantee=False``), and checks EVERY
configuration of each run (``res.q`` and ``res.q_final``) with an exact signed distance
that does not use this package's distance code: coal's GJK/EPA
(``DistanceRequest.enable_signed_distance``; negative inside, minus the penetration depth),
on every controlled pair:

- walls: every arm primitive against every wall;
- chest: every arm primitive against every chest box, except ``arm.chest_excluded`` (link,
  primitive or None, chest box or None);
- self: primitives of links i and j >= i + 2, except ``arm.self_excluded_pairs``.

Pairs whose axis-aligned boxes are more than ``PRUNE`` (0.1 m) apart are skipped (their
distance is larger than that, far above d_safe). Poses come from the arm's forward
kinematics (``arm.primitive_htm_from_frames``, the poses ``arm.primitives(q)`` gives; checked
once per scene).

Prints numbers, no pass/fail:

    python benchmarks/bench_safety.py [--scenes 120] [--dt 0.03 0.1] [--seed0 0] [--jobs 2]

``--jobs N`` spreads the scenes over N processes; each process runs the guarantee-on and
guarantee-off runs of its scenes one after the other, so the time ratio compares steps
measured in the same process.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections import Counter

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")

import coal  # noqa: E402

import uaibot_davinci as ud  # noqa: E402
from uaibot_davinci.collision import BALL, BOX, CYLINDER  # noqa: E402

#: Pairs whose AABBs are farther apart than this (m) are not measured.
PRUNE = 0.1
#: The promise's tolerance, m.
TOL_PROMISE = 1e-4
FAMILIES = ("walls", "chest", "self")


# ------------------------------------------------------------------ the coal reference
def _coal_shape(kind: int, half: np.ndarray):
    if kind == BOX:
        return coal.Box(*(2.0 * half))                     # full sizes x, y, z
    if kind == CYLINDER:
        return coal.Cylinder(float(half[0]), float(2.0 * half[2]))  # radius, full length on z
    if kind == BALL:
        return coal.Sphere(float(half[0]))
    raise ValueError(f"unknown primitive kind {kind}")


def _extent(kind: np.ndarray, half: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """(..., 3) half extents of the world AABBs of primitives (kind (m,), half (m, 3),
    rot (..., m, 3, 3))."""
    box = np.abs(rot) @ half[..., None]                          # (..., m, 3, 1)
    box = box[..., 0]
    z = rot[..., :, 2]                                           # (..., m, 3) axis in world
    cyl = half[:, 0, None] * np.sqrt(np.clip(1.0 - z * z, 0.0, None)) \
        + half[:, 2, None] * np.abs(z)
    ball = np.broadcast_to(half[:, 0, None], box.shape)
    k = kind[:, None]
    return np.where(k == BOX, box, np.where(k == CYLINDER, cyl, ball))


class CoalReference:
    """Exact signed distances of every controlled pair of one arm in one scene, by coal."""

    def __init__(self, arm: ud.Manipulator, walls, chest: ud.RigidBody | None) -> None:
        self.arm = arm
        self.kind = np.asarray(arm.primitive_kind)
        self.half = np.asarray(arm.primitive_half)
        self.link = np.asarray(arm.primitive_link)
        self.index = np.asarray(arm.primitive_index_in_link)
        m = len(self.kind)
        self.shapes = [_coal_shape(int(k), h) for k, h in zip(self.kind, self.half)]
        obst, fam_of, label = [], [], []
        for j, w in enumerate(walls):
            obst.append(w)
            fam_of.append(0)
            label.append(f"wall {j} ({w.name})" if w.name else f"wall {j}")
        for j, c in enumerate(chest.primitives if chest is not None else []):
            obst.append(c)
            fam_of.append(1)
            label.append(f"chest box {j}")
        self.obst_shapes = [_coal_shape(int(o.kind), o.half) for o in obst]
        self.obst_tf = [coal.Transform3s(np.ascontiguousarray(o.htm[:3, :3]),
                                         np.ascontiguousarray(o.htm[:3, 3])) for o in obst]
        self.obst_label = label
        if obst:
            orot = np.stack([o.htm[:3, :3] for o in obst])
            opos = np.stack([o.htm[:3, 3] for o in obst])
            okind = np.array([o.kind for o in obst])
            ohalf = np.stack([o.half for o in obst])
            oext = _extent(okind, ohalf, orot)
            self.olo, self.ohi = opos - oext, opos + oext
        # pair lists: (arm primitive a, other b, family, b is an arm primitive)
        pa, pb, pf, ps = [], [], [], []
        # arm.chest_excluded: (link, primitive or None, chest primitive or None)
        excl = set(arm.chest_excluded)
        n_walls = fam_of.count(0)
        for i in range(m):
            for j, f in enumerate(fam_of):
                if f == 1 and excl & {(int(self.link[i]), p, o)
                                      for p in (None, int(self.index[i]))
                                      for o in (None, j - n_walls)}:
                    continue
                pa.append(i); pb.append(j); pf.append(f); ps.append(False)
        sx = {tuple(sorted(p)) for p in arm.self_excluded_pairs}
        for i in range(m):
            for j in range(i + 1, m):
                li, lj = int(self.link[i]), int(self.link[j])
                if abs(lj - li) >= 2 and tuple(sorted((li, lj))) not in sx:
                    pa.append(i); pb.append(j); pf.append(2); ps.append(True)
        self.pa, self.pb = np.array(pa), np.array(pb)
        self.pf, self.pself = np.array(pf), np.array(ps)
        self.request = coal.DistanceRequest()
        self.request.enable_signed_distance = True
        self.request.gjk_tolerance = 1e-9
        self.request.epa_tolerance = 1e-9
        self.request.gjk_max_iterations = 512
        self.request.epa_max_iterations = 512
        self.result = coal.DistanceResult()
        self.n_exact = 0

    def poses(self, Q: np.ndarray) -> np.ndarray:
        """(B, m, 4, 4) world poses of the arm's primitives at configurations Q (B, n)."""
        return self.arm.primitive_htm_from_frames(self.arm.frames(Q))

    def check_poses_match_primitives(self, q: np.ndarray) -> None:
        """The batched poses and sizes are those of ``arm.primitives(q)`` (the public objects)."""
        H = self.poses(q[None])[0]
        objs = [p for link in self.arm.primitives(q) for p in link]
        assert len(objs) == H.shape[0]
        for i, (h, p) in enumerate(zip(H, objs)):
            assert np.abs(h - p.htm).max() < 1e-12
            assert p.kind == self.kind[i] and np.array_equal(p.half, self.half[i])

    def min_by_family(self, Q: np.ndarray):
        """Per configuration (B,) and family: the smallest signed distance (inf when every
        pair is pruned), and the pair that gives it (index into the pair list)."""
        B = Q.shape[0]
        H = self.poses(Q)
        rot, pos = H[..., :3, :3], H[..., :3, 3]
        ext = _extent(self.kind, self.half, rot)
        lo, hi = pos - ext, pos + ext                                    # (B, m, 3)
        # AABB distance of every pair at every configuration (B, P): the other primitive is
        # an arm primitive (self pairs, index b) or an obstacle (index m + b)
        m = len(self.kind)
        if hasattr(self, "olo"):
            lo = np.concatenate([lo, np.broadcast_to(self.olo, (B,) + self.olo.shape)], axis=1)
            hi = np.concatenate([hi, np.broadcast_to(self.ohi, (B,) + self.ohi.shape)], axis=1)
        other = np.where(self.pself, self.pb, m + self.pb)
        a_lo, a_hi = lo[:, self.pa], hi[:, self.pa]
        b_lo, b_hi = lo[:, other], hi[:, other]
        gap = np.maximum(np.maximum(b_lo - a_hi, a_lo - b_hi), 0.0)
        near = np.einsum("bpk,bpk->bp", gap, gap) <= PRUNE * PRUNE
        best = np.full((B, 3), np.inf)
        who = np.full((B, 3), -1, dtype=np.int64)
        req, res = self.request, self.result
        cols = np.flatnonzero(near.any(axis=0))
        tf_cache: dict[tuple[int, int], coal.Transform3s] = {}

        def tf(b: int, i: int) -> coal.Transform3s:
            t = tf_cache.get((b, i))
            if t is None:
                t = tf_cache[(b, i)] = coal.Transform3s(np.ascontiguousarray(rot[b, i]),
                                                        np.ascontiguousarray(pos[b, i]))
            return t

        for p in cols.tolist():
            a, o, f, s = int(self.pa[p]), int(self.pb[p]), int(self.pf[p]), bool(self.pself[p])
            sa = self.shapes[a]
            sb = self.shapes[o] if s else self.obst_shapes[o]
            for b in np.flatnonzero(near[:, p]).tolist():
                tb = tf(b, o) if s else self.obst_tf[o]
                res.clear()
                d = coal.distance(sa, tf(b, a), sb, tb, req, res)
                self.n_exact += 1
                if d < best[b, f]:
                    best[b, f], who[b, f] = d, p
        return best, who

    def describe(self, p: int) -> str:
        a, o = int(self.pa[p]), int(self.pb[p])
        what = f"link {self.link[a]} primitive {self.index[a]}"
        if self.pself[p]:
            return f"{what} vs link {self.link[o]} primitive {self.index[o]}"
        return f"{what} vs {self.obst_label[o]}"


# ------------------------------------------------------------------ one scene
def run_scene(seed: int, dts: list[float]) -> list[dict] | None:
    """All runs of one scene (None when its start is not clear)."""
    scene = ud.scenes.random_thesis(seed)
    if not ud.scenes.start_is_clear(scene):
        return None
    ref = CoalReference(scene.arm, scene.walls, scene.chest)
    ref.check_poses_match_primitives(scene.q_start)
    out = []
    for dt in dts:
        for guarantee in (True, False):
            ctrl = ud.QPController(scene.arm, target=scene.target, obstacles=scene.walls,
                                   chest=scene.chest, guarantee=guarantee)
            res = ctrl.run(scene.q_start, dt=dt)
            out.append(_measure(seed, dt, guarantee, res, ref))
    return out


def _measure(seed: int, dt: float, guarantee: bool, res: ud.RunResult,
             ref: CoalReference) -> dict:
    Q = np.vstack([res.q, res.q_final[None]])
    t0 = time.perf_counter()
    best, who = ref.min_by_family(Q)
    check = time.perf_counter() - t0
    d_safe = res.d_safe
    worst = {}
    for f, name in enumerate(FAMILIES):
        k = int(np.argmin(best[:, f]))
        d = float(best[k, f])
        worst[name] = (d - d_safe, k, ref.describe(int(who[k, f])) if np.isfinite(d) else "")
    step_time = res.build_time + res.solve_time + res.check_time
    return {"seed": seed, "dt": dt, "guarantee": guarantee, "status": res.status,
            "end_reason": res.end_reason, "steps": res.steps, "worst": worst,
            "min_dist": float(best.min()), "shortened": int(np.sum(res.step_fraction < 1.0)),
            "softened": int(np.sum(res.softened)), "step_time": step_time,
            "check_s": check, "configs": Q.shape[0]}


def _worker(args):
    seed, dts = args
    return seed, run_scene(seed, dts)


# ------------------------------------------------------------------ report
def _report(runs: list[dict], dts: list[float]) -> None:
    for dt in dts:
        on = [r for r in runs if r["dt"] == dt and r["guarantee"]]
        off = [r for r in runs if r["dt"] == dt and not r["guarantee"]]
        print(f"\n=== dt = {dt} s: {len(on)} scenes ===")
        for label, rr in (("guarantee on (default)", on), ("guarantee=False", off)):
            margin = np.array([min(v[0] for v in r["worst"].values()) for r in rr])
            below = margin < -TOL_PROMISE
            below_mm = margin < -1e-3
            inside = np.array([r["min_dist"] < 0.0 for r in rr])
            st = Counter(f"{r['status']}" + (f" ({r['end_reason']})" if r["end_reason"] else "")
                         for r in rr)
            print(f"-- {label}")
            print("   statuses: " + ", ".join(f"{k} {v}" for k, v in sorted(st.items())))
            print(f"   runs below d_safe - 0.1 mm (the promise): {int(below.sum())}; "
                  f"below d_safe - 1 mm: {int(below_mm.sum())}; inside an obstacle (< 0): "
                  f"{int(inside.sum())}")
            for name in FAMILIES:
                m = np.array([r["worst"][name][0] for r in rr])
                fin = m[np.isfinite(m)]
                w = f"{1e3 * fin.min():+.3f} mm" if fin.size else "none within 0.1 m"
                print(f"   {name:5s}: worst margin (distance - d_safe) {w}; runs below the "
                      f"promise {int(np.sum(m < -TOL_PROMISE))}")
            print(f"   worst margin over all families: {1e3 * margin.min():+.3f} mm; runs that "
                  f"come within 1 mm of d_safe (the rows were active): "
                  f"{int(np.sum(margin < 1e-3))}")
            if label.startswith("guarantee on"):
                sh = np.array([r["shortened"] for r in rr])
                so = np.array([r["softened"] for r in rr])
                steps = np.array([r["steps"] for r in rr])
                print(f"   guarantee activity: steps shortened {int(sh.sum())} in "
                      f"{int((sh > 0).sum())} runs; softened steps {int(so.sum())} in "
                      f"{int((so > 0).sum())} runs; of {int(steps.sum())} steps")
            for r in rr:
                for name in FAMILIES:
                    mg, k, pair = r["worst"][name]
                    if mg < -TOL_PROMISE:
                        print(f"   BELOW: seed {r['seed']} dt {dt} step {k} ({r['status']}) "
                              f"{name}: {pair}: margin {1e3 * mg:+.3f} mm")
        t_on = np.concatenate([r["step_time"] for r in on]) if on else np.zeros(0)
        t_off = np.concatenate([r["step_time"] for r in off]) if off else np.zeros(0)
        if t_on.size and t_off.size:
            print(f"-- cost: median step (build + solve + check) {1e3 * np.median(t_on):.3f} ms "
                  f"with the guarantee, {1e3 * np.median(t_off):.3f} ms without: ratio "
                  f"{np.median(t_on) / np.median(t_off):.2f}x (mean {np.mean(t_on) * 1e3:.3f} / "
                  f"{np.mean(t_off) * 1e3:.3f} ms, ratio {np.mean(t_on) / np.mean(t_off):.2f}x; "
                  f"p99 {1e3 * np.percentile(t_on, 99):.3f} / "
                  f"{1e3 * np.percentile(t_off, 99):.3f} ms)")


def reproducer(dts: list[float]) -> None:
    """The issue's reproducer: the thesis walls moved by trn(-0.04, 0.08, -0.08)."""
    scene = ud.scenes.thesis()
    walls = [w.moved(ud.trn([-0.04, 0.08, -0.08])) for w in scene.walls]
    ref = CoalReference(scene.arm, walls, scene.chest)
    parts = []
    for dt in dts:
        for g in (True, False):
            res = ud.QPController(scene.arm, target=scene.target, obstacles=walls,
                                  chest=scene.chest, guarantee=g).run(scene.q_start, dt=dt)
            best, _ = ref.min_by_family(np.vstack([res.q, res.q_final[None]]))
            parts.append(f"dt {dt} {'on' if g else 'off'}: {1e3 * best[:, 0].min():.2f} mm "
                         f"({res.status}, {res.steps} steps)")
    print("\nreproducer (thesis walls moved by trn(-0.04, 0.08, -0.08)), closest wall over the "
          "run, guarantee on/off: " + "; ".join(parts))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=120, help="scenes with a clear start to run")
    ap.add_argument("--dt", type=float, nargs="+", default=[0.03, 0.1])
    ap.add_argument("--seed0", type=int, default=0, help="first seed")
    ap.add_argument("--jobs", type=int, default=1, help="processes")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    # warm up (numba compilation) before anything is timed
    warm = ud.scenes.thesis()
    ud.QPController(warm.arm, target=warm.target, obstacles=warm.walls,
                    chest=warm.chest).run(warm.q_start, max_steps=5)
    runs: list[dict] = []
    skipped: list[int] = []
    seed = args.seed0
    done = 0
    if args.jobs > 1:
        import multiprocessing as mp
        with mp.get_context("fork").Pool(args.jobs) as pool:
            while done < args.scenes:
                batch = list(range(seed, seed + int(1.1 * (args.scenes - done)) + 2))
                seed = batch[-1] + 1
                for s, out in pool.imap(_worker, [(s, args.dt) for s in batch]):
                    if done >= args.scenes:
                        break
                    if out is None:
                        skipped.append(s)
                    else:
                        runs += out
                        done += 1
    else:
        while done < args.scenes:
            out = run_scene(seed, args.dt)
            if out is None:
                skipped.append(seed)
            else:
                runs += out
                done += 1
            seed += 1
    last = max(r["seed"] for r in runs) if runs else args.seed0
    skipped = [s for s in skipped if s <= last]
    print(f"scenes run: {done} (seeds {args.seed0}..{last}); skipped, start not clear "
          f"(closer than d_safe = 0.01 m): {len(skipped)}; runs {len(runs)} "
          f"(guarantee on and off, dt {args.dt}); configurations checked with coal: "
          f"{sum(r['configs'] for r in runs)}, coal check "
          f"{sum(r['check_s'] for r in runs):.1f} s")
    _report(runs, args.dt)
    reproducer(args.dt)
    print(f"\ntotal {time.perf_counter() - t_start:.0f} s", file=sys.stderr)


if __name__ == "__main__":
    main()
