"""What the page explains: the distances of the recorded arms at every drawn frame.

Measured here, once per page, with the arms' own distance calls (``compute_dist``,
``compute_dist_chest``, ``compute_dist_auto``, ``compute_dist_arm``) at the drawn
configurations: a control result records only each family's minimum (which they match), not
the pairs or witness points. :func:`measure_highlights` returns the page's ``analysis`` block.

The closest pair's segment joins its two closest points; for an overlapping pair (d < 0) it
runs from the arm's deepest point along the normal by the depth -d (the motion that would
separate them), so that its length is |d| either way.

Three levels light a pair's bodies: the near band (d_safe <= d < near band, by default
2 d_safe: the approach a collision-avoiding run shows, since its controller keeps d >= d_safe),
closer than d_safe, and penetration (d < 0). The closest pair of every family (obstacles,
chest, self, other arms) is kept per frame with its witness segment, and the run's closest
approach per family, so that the page can draw the arm's approach to a wall even when a
closer self pair (inside the instrument) exists.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from ._encoding import b64
from .bodies import SceneBodies
from .tracks import Track

__all__ = ["MEASURE_DIST", "FAMILY_LABEL", "LEVEL_D_SAFE", "LEVEL_PENETRATION",
           "Highlights", "measure_highlights"]

#: pairs farther apart than this (m) are not measured for the page (the readout says "> 0.3 m");
#: the controller prunes at its mu (0.1 to 0.25 m by default) in the same way
MEASURE_DIST = 0.3
#: the readout's name of each pair family
FAMILY_LABEL = {"external": "obstacles", "chest": "chest", "self": "self", "arms": "arms"}
#: a body's highlight level in the page's ``hl`` codes (2 bits): closer than d_safe, in
#: penetration (d < 0); the bodies only in the near band (d_safe <= d < near band) are listed
#: apart (``hlNear``), so that ``hl`` means what it meant before the near band existed
LEVEL_D_SAFE, LEVEL_PENETRATION = 1, 2


def _segment(rows: Any, i: int) -> np.ndarray:
    """(2, 3) the witness segment of row ``i``: apart, the two closest points; overlapping,
    the arm's deepest point and where the separating translation (depth along the normal)
    takes it (its length is |d| either way)."""
    d = rows.dist[i]
    end = rows.point_obstacle[i] if d >= 0 else rows.point_robot[i] - d * rows.normal[i]
    return np.stack([rows.point_robot[i], end])


class Highlights:
    """The per-frame findings while the pairs are measured: closest distance per family and
    per arm, the closest pair's witness segment per arm and per family, the lit bodies and
    the points of close pairs (for framing).

    Args:
        n_frames: F.
        families: the pair families the scene has, in the readout's order.
        n_arms: A, the recorded arms.
        d_safe: the distance below which a pair is closer than d_safe, m.
        near_band: the near band, m (>= d_safe): pairs closer than it are lit.
    """

    def __init__(self, n_frames: int, families: Sequence[str], n_arms: int,
                 d_safe: float, near_band: float | None = None) -> None:
        self.families = list(families)
        self.fam_index = {f: i for i, f in enumerate(self.families)}
        self.d_safe = d_safe
        self.near_band = d_safe if near_band is None else near_band
        self.dist = np.full((n_frames, len(self.families)), np.inf)
        self.fam_closest = np.full((n_frames, len(self.families), 2, 3), np.nan)
        self.closest = np.full((n_frames, n_arms, 2, 3), np.nan)
        self.closest_d = np.full((n_frames, n_arms), np.inf)
        self.levels: list[dict[int, int]] = [{} for _ in range(n_frames)]
        self.band: list[set[int]] = [set() for _ in range(n_frames)]
        self.near: list[np.ndarray] = []

    def take(self, k: int, fam: str, rows: Any, slots: tuple[int, ...],
             body_a: Any, body_b: Any) -> None:
        """The distance rows of family ``fam`` at frame ``k``, measured for the arms in
        ``slots``; ``body_a(r)`` / ``body_b(r)`` give the page body of row r's two sides (or
        None when it is not drawn)."""
        if not len(rows):
            return
        d = rows.dist
        i = int(np.argmin(d))
        fi = self.fam_index[fam]
        seg = None
        if d[i] < self.dist[k, fi]:
            seg = _segment(rows, i)
            self.dist[k, fi] = float(d[i])
            self.fam_closest[k, fi] = seg
        for a in slots:
            if d[i] < self.closest_d[k, a]:
                self.closest_d[k, a] = float(d[i])
                self.closest[k, a] = _segment(rows, i) if seg is None else seg
        close = np.flatnonzero(d < 0.1)
        if close.size and k % 4 == 0:
            self.near.append(rows.point_robot[close])
        levels, band = self.levels[k], self.band[k]
        for r in np.flatnonzero(d < self.near_band):
            lit = d[r] < self.d_safe
            level = LEVEL_PENETRATION if d[r] < 0 else LEVEL_D_SAFE
            for body in (body_a(r), body_b(r)):
                if body is None:
                    continue
                if not lit:
                    band.add(body)
                elif levels.get(body, 0) < level:
                    levels[body] = level

    def near_only(self, k: int) -> list[int]:
        """The bodies of frame ``k`` lit only by the near band (in no pair closer than
        d_safe), sorted."""
        return sorted(self.band[k] - set(self.levels[k]))

    def run_closest(self) -> list[dict[str, Any]]:
        """Per family, the run's closest approach: ``{"family", "frame", "d"}`` (the first
        frame of the minimum), for the families that had a pair within MEASURE_DIST."""
        out = []
        for fi, fam in enumerate(self.families):
            col = self.dist[:, fi]
            if np.isfinite(col).any():
                k = int(np.argmin(col))
                out.append({"family": fam, "frame": k, "d": float(col[k])})
        return out


def _measure_arm(h: Highlights, tr: Track, Q: np.ndarray, slot: int,
                 layout: SceneBodies) -> None:
    """One recorded arm at ``Q`` (F, n): against the obstacles, every chest and itself."""
    arm = tr.arm
    aid = id(arm)
    prim_body, obstacle_body, chest_body = layout.prim_body, layout.obstacle_body, \
        layout.chest_body
    slots = (slot,)

    def own(r: int, rows: Any, _aid: int = aid) -> int | None:
        return prim_body.get((_aid, int(rows.link[r]), int(rows.primitive[r])))

    if layout.obstacles:
        batch = arm.compute_dist(layout.obstacles, Q, max_dist=MEASURE_DIST)
        for k, rows in enumerate(batch):
            h.take(k, "external", rows, slots, lambda r, rw=rows: own(r, rw),
                   lambda r, rw=rows: obstacle_body[int(rw.obstacle[r])])
    for chest in layout.chests:
        batch = arm.compute_dist_chest(chest, Q, max_dist=MEASURE_DIST)
        for k, rows in enumerate(batch):
            h.take(k, "chest", rows, slots, lambda r, rw=rows: own(r, rw),
                   lambda r, rw=rows, c=id(chest): chest_body.get((c, int(rw.obstacle[r]))))
    batch = arm.compute_dist_auto(Q, max_dist=MEASURE_DIST)
    for k, rows in enumerate(batch):
        h.take(k, "self", rows, slots, lambda r, rw=rows: own(r, rw),
               lambda r, rw=rows: prim_body.get((aid, int(rw.obstacle_link[r]),
                                                 int(rw.obstacle[r]))))


def _measure_arm_pairs(h: Highlights, tracks: list[Track], configs: dict[str, np.ndarray],
                       arm_pairs: Sequence[tuple[int, int]],
                       arm_excluded: dict[int, tuple], prim_body: dict) -> None:
    """The pairs of recorded arms (ids) that the result measured, frame by frame, each arm
    without the link pairs its cart excludes."""
    arm_slot = {id(tr.arm): a for a, tr in enumerate(tracks)}
    by_id = {id(tr.arm): tr for tr in tracks}
    for ida, idb in arm_pairs:
        if ida not in by_id or idb not in by_id:
            continue
        ta, tb = by_id[ida], by_id[idb]
        Qa, Qb = configs[ta.label], configs[tb.label]
        excluded = arm_excluded.get(ida, ())
        for k in range(Qa.shape[0]):
            rows = ta.arm.compute_dist_arm(tb.arm, Qa[k], Qb[k], max_dist=MEASURE_DIST,
                                           exclude=excluded)
            h.take(k, "arms", rows, (arm_slot[ida], arm_slot[idb]),
                   lambda r, rw=rows: prim_body.get((ida, int(rw.link[r]), int(rw.primitive[r]))),
                   lambda r, rw=rows: prim_body.get((idb, int(rw.obstacle_link[r]),
                                                     int(rw.obstacle[r]))))


def measure_highlights(tracks: list[Track], configs: dict[str, np.ndarray], times: np.ndarray,
                       d_safe: float, layout: SceneBodies,
                       arm_pairs: Sequence[tuple[int, int]],
                       arm_excluded: dict[int, tuple],
                       near_band: float | None = None) -> dict[str, Any] | None:
    """Distances of the recorded arms ``tracks`` at every frame (``configs``: label -> (F, n)
    drawn configurations; ``times`` (F,)): the page's highlights, closest pairs and readout
    (base64), and ``near``: witness points of pairs within 0.1 m (for framing). None without
    recorded arms.

    Per frame k: ``hl`` codes ``4 * body + level`` (level 1: 0 <= d < d_safe, amber; 2: d < 0,
    red) for both bodies of every such pair, and ``hlNear`` the other bodies of the pairs in
    the near band d_safe <= d < ``near_band`` (None: d_safe, no band; amber too); per recorded arm the closest pair (``closest``: (F, A, 2, 3)
    witness points, ``closest_d`` (F, A) m); per family the scene has (``families``) the
    closest distance (``dist`` (F, nfam) m, inf: no pair within :data:`MEASURE_DIST`) and
    its witness segment (``famClosest`` (F, nfam, 2, 3), NaN: none), the run's closest
    approach per family (``runClosest``: frame and distance) and per arm the task error
    (``err`` (F, A, 2): m, deg; NaN: none).
    """
    if not tracks:
        return None
    nf = times.shape[0]
    families = (["external"] if layout.obstacles else []) + \
        (["chest"] if layout.chests else []) + ["self"] + (["arms"] if arm_pairs else [])
    h = Highlights(nf, families, len(tracks), d_safe, near_band)
    for a, tr in enumerate(tracks):
        _measure_arm(h, tr, configs[tr.label], a, layout)
    _measure_arm_pairs(h, tracks, configs, arm_pairs, arm_excluded, layout.prim_body)
    err = np.full((nf, len(tracks), 2), np.nan)
    for a, tr in enumerate(tracks):
        et, _, _ = tr.events()
        idx = np.searchsorted(et, times, side="right") - 1
        has = idx >= 0
        err[has, a] = tr.errors()[idx[has]]
    codes = [np.array([4 * b + lv for b, lv in sorted(lv_k.items())], dtype=np.int64)
             for lv_k in h.levels]
    off = np.concatenate([[0], np.cumsum([len(c) for c in codes])])
    allc = np.concatenate(codes) if off[-1] else np.zeros(0, dtype=np.int64)
    band = [np.array(h.near_only(k), dtype=np.int64) for k in range(nf)]
    band_off = np.concatenate([[0], np.cumsum([len(b) for b in band])])
    band_all = np.concatenate(band) if band_off[-1] else np.zeros(0, dtype=np.int64)
    return {
        "dSafe": d_safe,
        "nearBand": h.near_band,
        "measure": MEASURE_DIST,
        "families": families,
        "labels": [FAMILY_LABEL.get(f, f) for f in families],
        "arms": [tr.label for tr in tracks],
        "errPose": [bool(tr.err_pose) for tr in tracks],
        "dist": b64(h.dist, "f4"),
        "closest": b64(h.closest, "f4"),
        "closest_d": b64(h.closest_d, "f4"),
        "famClosest": b64(h.fam_closest, "f4"),
        "runClosest": h.run_closest(),
        "err": b64(err, "f4"),
        "hl": {"off": b64(off, "u4"), "code": b64(allc, "u4")},
        "hlNear": {"off": b64(band_off, "u4"), "body": b64(band_all, "u4")},
        "near": np.concatenate(h.near) if h.near else np.zeros((0, 3)),
    }
