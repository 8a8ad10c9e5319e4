"""Branching skeletons for shrubs and branched herbs, and their stem meshes.

Two growth models produce the same `Skeleton` (a tree of nodes stored in growth order):
- `space_colonization` (Runions et al. 2007) fills a crown envelope given as attraction points
  (boxwood-type shrubs, where the envelope matters more than the branch rules);
- `recursive_branching` is Weber-Penn-style recursion with per-order length, down-angle, golden
  rotation, curvature and tropism (erect herbs, where the branch rules matter).
`pipe_radii` gives node radii by the pipe model (r_parent^e = Σ r_child^e), `Skeleton.chains`
splits the tree into branches (one organ each), and `sweep_chains` meshes all branches in one
vectorised rotation-minimising-frame sweep (the shared per-path `stems.tube` loops in Python
over points, too slow for hundreds of twigs).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sempnbv_cli.geometry.types import STEM, LabeledMesh
from sempnbv_cli.plants.phyllotaxis import GOLDEN_ANGLE_RAD
from sempnbv_cli.plants.stems import MIN_STEM_RADIUS_M


@dataclass
class Chain:
    """One branch of a skeleton: node indices base→tip (a lateral starts at its parent's node)
    and its branch order (0 = trunk / main axis)."""

    nodes: np.ndarray
    order: int


@dataclass
class Skeleton:
    """A tree of nodes: positions (N,3) m and parents (N,) with -1 for roots and parents[i] < i.

    `branch` (N,) optionally names the branch each node belongs to (recursive growth knows its
    branches); without it, branches follow the pipe-model rule that a branch continues into the
    child carrying the most tips.
    """

    positions: np.ndarray
    parents: np.ndarray
    branch: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.positions = np.asarray(self.positions, dtype=np.float64).reshape(-1, 3)
        self.parents = np.asarray(self.parents, dtype=np.int64).reshape(-1)
        if len(self.positions) != len(self.parents):
            raise ValueError("Skeleton: positions and parents lengths differ")
        if np.any(self.parents >= np.arange(len(self.parents))):
            raise ValueError("Skeleton: every parent must precede its child (parents[i] < i)")

    @property
    def n_nodes(self) -> int:
        return len(self.parents)

    def n_children(self) -> np.ndarray:
        """Number of children of every node (N,)."""
        p = self.parents[self.parents >= 0]
        return np.bincount(p, minlength=self.n_nodes)

    def tips(self) -> np.ndarray:
        """Indices of the nodes without children (branch ends)."""
        return np.flatnonzero(self.n_children() == 0)

    def tip_counts(self) -> np.ndarray:
        """Number of tips in the subtree of every node (N,), a tip counting itself."""
        count = (self.n_children() == 0).astype(np.int64)
        par = self.parents.tolist()
        cnt = count.tolist()
        for i in range(self.n_nodes - 1, -1, -1):  # children come after parents
            if par[i] >= 0:
                cnt[par[i]] += cnt[i]
        return np.asarray(cnt, dtype=np.int64)

    def segment_lengths(self) -> np.ndarray:
        """Length (N,) m of the segment from each node's parent to the node (0 for roots)."""
        has = self.parents >= 0
        out = np.zeros(self.n_nodes)
        out[has] = np.linalg.norm(self.positions[has] - self.positions[self.parents[has]], axis=1)
        return out

    def chains(self) -> list[Chain]:
        """Split the tree into branches base→tip; a lateral chain starts at its parent node so
        the swept tubes join."""
        n = self.n_nodes
        if self.branch is not None:
            branch = np.asarray(self.branch, dtype=np.int64)
        else:
            branch = self._main_child_branches()
        order_of: dict[int, int] = {}
        # the branch's first node (in growth order) decides its parent branch and hence order
        firsts = np.full(int(branch.max()) + 1 if n else 0, n, dtype=np.int64)
        np.minimum.at(firsts, branch, np.arange(n))
        chains: list[Chain] = []
        members = np.argsort(branch, kind="stable")
        bounds = np.searchsorted(branch[members], np.arange(len(firsts) + 1))
        for b in range(len(firsts)):
            nodes = members[bounds[b]:bounds[b + 1]]
            if len(nodes) == 0:
                continue
            p = int(self.parents[firsts[b]])
            order = 0 if p < 0 else order_of[int(branch[p])] + 1
            order_of[b] = order
            if p >= 0:
                nodes = np.concatenate([[p], nodes])
            if len(nodes) >= 2:
                chains.append(Chain(nodes, order))
        return chains

    def _main_child_branches(self) -> np.ndarray:
        """Branch id per node: a node continues its parent's branch when it is the parent's child
        with the most tips (first such child on ties), otherwise it starts a new branch."""
        n = self.n_nodes
        tips = self.tip_counts()
        main_child = np.full(n, -1, dtype=np.int64)
        best = np.full(n, -1, dtype=np.int64)
        par = self.parents.tolist()
        tl = tips.tolist()
        for i in range(n):
            p = par[i]
            if p >= 0 and tl[i] > best[p]:
                best[p] = tl[i]
                main_child[p] = i
        branch = np.empty(n, dtype=np.int64)
        next_id = 0
        mc = main_child.tolist()
        for i in range(n):
            p = par[i]
            if p >= 0 and mc[p] == i:
                branch[i] = branch[p]
            else:
                branch[i] = next_id
                next_id += 1
        return branch


def pipe_radii(skeleton: Skeleton, tip_radius_m: float, exponent: float = 2.0,
               max_radius_m: float | None = None) -> np.ndarray:
    """Node radii (N,) by the pipe model: every tip has `tip_radius_m` and a node's radius^e is the
    sum of its children's radius^e, i.e. r = r_tip·(tips below)^(1/e). e = 2 is da Vinci's rule
    (area-preserving); larger e (≈ 2.5–3, Murray) gives the slimmer trunks of dense shrubs."""
    r = tip_radius_m * skeleton.tip_counts().astype(np.float64) ** (1.0 / exponent)
    if max_radius_m is not None:
        r = np.minimum(r, max_radius_m)
    return r


def space_colonization(rng: np.random.Generator, attractors: np.ndarray, roots: np.ndarray,
                       step_m: float, influence_m: float, kill_m: float, max_iter: int = 200,
                       initial_dir: np.ndarray | None = None, tropism: np.ndarray | None = None,
                       jitter: float = 0.1, max_children: int = 3,
                       max_nodes: int = 20000) -> Skeleton:
    """Grow a skeleton from `roots` (3,) or (K,3) towards attraction points (A,3) (Runions et al.
    2007); several roots give a multi-stemmed shrub, the roots competing for the crown.

    Each round every attraction point within `influence_m` of the skeleton pulls on its nearest
    node; pulled nodes grow one `step_m` along the mean pull (+ `tropism` vector, + Gaussian
    `jitter`), and points within `kill_m` of a node are consumed. Until the crown is within reach
    the roots grow straight along `initial_dir` (default up; (3,) or (K,3)) as trunks. A node grows at most
    `max_children` children, which stops the classic stalemate of opposed pulls.
    """
    att = np.asarray(attractors, dtype=np.float64).reshape(-1, 3)
    roots = np.asarray(roots, dtype=np.float64).reshape(-1, 3)
    k = len(roots)
    d0 = np.broadcast_to(np.array([0.0, 0.0, 1.0]) if initial_dir is None
                         else np.asarray(initial_dir, dtype=np.float64), (k, 3))
    d0 = d0 / np.linalg.norm(d0, axis=1, keepdims=True)
    trop = np.zeros(3) if tropism is None else np.asarray(tropism, dtype=np.float64)
    pos = np.empty((max_nodes, 3))
    par = np.empty(max_nodes, dtype=np.int64)
    kids = np.zeros(max_nodes, dtype=np.int64)
    pos[:k], par[:k], n = roots, -1, k
    alive = np.ones(len(att), dtype=bool)
    near_d = np.full(len(att), np.inf)
    near_i = np.zeros(len(att), dtype=np.int64)

    def absorb(start: int) -> None:
        """Update every live point's nearest node with the nodes added from `start`."""
        live = np.flatnonzero(alive)
        if len(live) == 0 or start >= n:
            return
        d = np.linalg.norm(att[live, None, :] - pos[None, start:n, :], axis=2)
        j = np.argmin(d, axis=1)
        dj = d[np.arange(len(live)), j]
        better = dj < near_d[live]
        near_d[live[better]] = dj[better]
        near_i[live[better]] = start + j[better]

    absorb(0)
    trunk_limit = max_nodes // 4
    tips = np.arange(k)
    while len(att) and not np.any(near_d[alive] < influence_m) and n + k < trunk_limit:
        pos[n:n + k], par[n:n + k] = pos[tips] + step_m * d0, tips
        kids[tips] += 1
        tips = np.arange(n, n + k)
        n += k
        absorb(n - k)
    for _ in range(max_iter):
        alive &= ~(near_d < kill_m)
        pulled = np.flatnonzero(alive & (near_d < influence_m))
        if len(pulled) == 0:
            break
        src = near_i[pulled]
        vec = att[pulled] - pos[src]
        vec /= np.maximum(np.linalg.norm(vec, axis=1, keepdims=True), 1e-12)
        grow, inv = np.unique(src, return_inverse=True)
        acc = np.zeros((len(grow), 3))
        np.add.at(acc, inv, vec)
        ok = kids[grow] < max_children
        grow, acc = grow[ok], acc[ok]
        if len(grow) == 0 or n + len(grow) > max_nodes:
            break
        acc /= np.maximum(np.linalg.norm(acc, axis=1, keepdims=True), 1e-12)
        acc += trop + jitter * rng.normal(size=acc.shape)
        acc /= np.maximum(np.linalg.norm(acc, axis=1, keepdims=True), 1e-12)
        m = len(grow)
        pos[n:n + m] = pos[grow] + step_m * acc
        par[n:n + m] = grow
        kids[grow] += 1
        n += m
        absorb(n - m)
    return Skeleton(pos[:n].copy(), par[:n].copy())


@dataclass(frozen=True)
class BranchLevel:
    """Weber-Penn-style parameters of one branch order (ranges are sampled per branch).

    n_children: laterals grown on each parent branch of the previous order;
    length_frac: lateral length as a fraction of the parent's length, times (1 − length_decay·t)
      where t ∈ [0,1] is where it sits along the parent (upper laterals shorter);
    down_angle_rad: angle between the lateral and the parent's tangent;
    start_frac: the part of the parent (fractions of its length) that carries laterals;
    curve_rad: total random bend over the branch; tropism_rad: total turn towards +z (negative:
      towards −z) over the branch; segments: polyline segments per branch.
    """

    n_children: tuple[int, int] = (2, 4)
    length_frac: tuple[float, float] = (0.4, 0.6)
    length_decay: float = 0.5
    down_angle_rad: tuple[float, float] = (0.6, 0.9)
    start_frac: tuple[float, float] = (0.3, 0.95)
    curve_rad: float = 0.3
    tropism_rad: float = 0.0
    segments: int = 8


def recursive_branching(rng: np.random.Generator, bases: np.ndarray, directions: np.ndarray,
                        lengths_m: np.ndarray, trunk: BranchLevel,
                        levels: list[BranchLevel]) -> tuple[Skeleton, np.ndarray]:
    """Grow axes from `bases` (K,3) along `directions` (K,3) with `lengths_m` (K,) using the
    `trunk` shape parameters, then recurse: each branch of order k carries laterals of order k+1
    described by `levels[k]`. Laterals sit on parent nodes, at golden-angle azimuths around the
    parent. Returns the skeleton (with its `branch` ids) and each branch's order (B,)."""
    bases = np.asarray(bases, float).reshape(-1, 3)
    dirs = np.asarray(directions, float).reshape(-1, 3)
    lens = np.asarray(lengths_m, float).reshape(-1)
    positions = [bases]
    parents = [np.full(len(bases), -1, dtype=np.int64)]
    branch_ids = [np.arange(len(bases))]
    orders = [np.zeros(len(bases), dtype=np.int64)]
    n_nodes, n_branches = len(bases), len(bases)
    # grow order-0 axes, then each order's laterals from the previous order's polylines
    pts = _grow(rng, bases, dirs, lens, trunk)
    first_idx = np.arange(len(bases))  # order-0 axes start at their own root nodes
    level_pts, level_lens = pts, lens
    body_idx = n_nodes + np.arange(pts.shape[0] * trunk.segments).reshape(pts.shape[0], -1)
    positions.append(pts[:, 1:].reshape(-1, 3))
    parents.append(np.concatenate([first_idx[:, None], body_idx[:, :-1]], axis=1).reshape(-1))
    branch_ids.append(np.repeat(np.arange(len(bases)), trunk.segments))
    n_nodes += pts.shape[0] * trunk.segments
    level_nodes = np.concatenate([first_idx[:, None], body_idx], axis=1)  # (B, S+1) node ids
    for k, lev in enumerate(levels):
        prev_lev = trunk if k == 0 else levels[k - 1]
        B, S1 = level_nodes.shape
        att_node, att_t, att_par = [], [], []
        for b in range(B):
            lo, hi = lev.start_frac
            slots = np.arange(max(1, int(np.ceil(lo * prev_lev.segments))),
                              min(S1 - 1, int(np.floor(hi * prev_lev.segments))) + 1)
            if len(slots) == 0:
                continue
            m = min(int(rng.integers(lev.n_children[0], lev.n_children[1] + 1)), len(slots))
            if m <= 0:
                continue
            chosen = np.sort(rng.choice(slots, size=m, replace=False))
            att_node.append(chosen)
            att_t.append(chosen / prev_lev.segments)
            att_par.append(np.full(m, b))
        if not att_node:
            break
        slot = np.concatenate(att_node)
        t = np.concatenate(att_t)
        pb = np.concatenate(att_par)
        c = len(slot)
        base_pts = level_pts[pb, slot]
        tang = level_pts[pb, np.minimum(slot + 1, S1 - 1)] - level_pts[pb, slot - 1]
        tang /= np.maximum(np.linalg.norm(tang, axis=1, keepdims=True), 1e-12)
        az = GOLDEN_ANGLE_RAD * np.arange(c) + rng.uniform(0, 2 * np.pi) + rng.uniform(-0.3, 0.3, c)
        down = rng.uniform(*lev.down_angle_rad, size=c)
        child_dirs = _tilt(tang, down, az)
        child_lens = (level_lens[pb] * rng.uniform(*lev.length_frac, size=c)
                      * (1.0 - lev.length_decay * t))
        pts = _grow(rng, base_pts, child_dirs, child_lens, lev)
        first = level_nodes[pb, slot]
        body = n_nodes + np.arange(c * lev.segments).reshape(c, -1)
        positions.append(pts[:, 1:].reshape(-1, 3))
        parents.append(np.concatenate([first[:, None], body[:, :-1]], axis=1).reshape(-1))
        branch_ids.append(np.repeat(n_branches + np.arange(c), lev.segments))
        orders.append(np.full(c, k + 1, dtype=np.int64))
        n_nodes += c * lev.segments
        n_branches += c
        level_nodes = np.concatenate([first[:, None], body], axis=1)
        level_pts, level_lens = pts, child_lens
    skel = Skeleton(np.concatenate(positions), np.concatenate(parents), np.concatenate(branch_ids))
    return skel, np.concatenate(orders)


def _tilt(axis: np.ndarray, angle: np.ndarray, azimuth: np.ndarray) -> np.ndarray:
    """Unit vectors (C,3) at `angle` from each unit `axis` (C,3), at `azimuth` around it."""
    ref = np.where(np.abs(axis[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    e1 = np.cross(axis, ref)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(axis, e1)
    perp = np.cos(azimuth)[:, None] * e1 + np.sin(azimuth)[:, None] * e2
    return np.cos(angle)[:, None] * axis + np.sin(angle)[:, None] * perp


def _grow(rng: np.random.Generator, bases: np.ndarray, dirs: np.ndarray, lengths: np.ndarray,
          lev: BranchLevel) -> np.ndarray:
    """Turtle-grow C branches at once: (C, S+1, 3) polylines with a per-step random bend and a
    turn towards ±z."""
    c, s = len(bases), lev.segments
    step = (np.asarray(lengths, float) / s)[:, None]
    d = np.asarray(dirs, float) / np.linalg.norm(dirs, axis=1, keepdims=True)
    pts = np.empty((c, s + 1, 3))
    pts[:, 0] = bases
    bend_axis = rng.normal(size=(c, 3))
    up = np.array([0.0, 0.0, 1.0])
    for j in range(s):
        pts[:, j + 1] = pts[:, j] + step * d
        wob = lev.curve_rad / s * (bend_axis + 0.5 * rng.normal(size=(c, 3)))
        d = d + np.cross(wob, d)
        # tropism: rotate towards +z by tropism_rad/s, never past vertical
        lift = up - (d @ up)[:, None] * d
        nl = np.linalg.norm(lift, axis=1, keepdims=True)
        d = d + np.tan(lev.tropism_rad / s) * np.where(nl > 1e-9, lift / np.maximum(nl, 1e-12), 0.0)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
    return pts


def batched_frames(paths: np.ndarray, lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation-minimising normals and binormals (B,P,3) for B polylines padded to P points
    (`lengths` (B,) valid points each), by the same double-reflection rule as
    `stems.rotation_minimizing_frames` but vectorised over the paths."""
    p = np.asarray(paths, dtype=np.float64)
    B, P, _ = p.shape
    valid_seg = np.arange(P - 1)[None, :] < (np.asarray(lengths)[:, None] - 1)
    d = np.diff(p, axis=1) * valid_seg[..., None]
    seg = np.linalg.norm(d, axis=2, keepdims=True)
    d = d / np.maximum(seg, 1e-12)
    tan = np.zeros_like(p)
    tan[:, 0] = d[:, 0]
    if P > 2:
        mid = d[:, :-1] + d[:, 1:]
        nm = np.linalg.norm(mid, axis=2, keepdims=True)
        tan[:, 1:-1] = np.where(nm > 1e-9, mid / np.maximum(nm, 1e-12), d[:, :-1])
    tan[:, -1] = d[:, -1]
    t0 = tan[:, 0]
    ref = np.where(np.abs(t0[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    r = np.cross(t0, ref)
    r /= np.maximum(np.linalg.norm(r, axis=1, keepdims=True), 1e-12)
    nrm = np.empty_like(p)
    nrm[:, 0] = r
    for i in range(P - 1):
        v1 = p[:, i + 1] - p[:, i]
        c1 = np.sum(v1 * v1, axis=1, keepdims=True)
        moving = c1 > 1e-20
        c1s = np.where(moving, c1, 1.0)
        rl = nrm[:, i] - (2.0 / c1s) * np.sum(v1 * nrm[:, i], axis=1, keepdims=True) * v1
        tl = tan[:, i] - (2.0 / c1s) * np.sum(v1 * tan[:, i], axis=1, keepdims=True) * v1
        v2 = tan[:, i + 1] - tl
        c2 = np.sum(v2 * v2, axis=1, keepdims=True)
        nxt = np.where(c2 > 1e-20, rl - (2.0 / np.where(c2 > 1e-20, c2, 1.0))
                       * np.sum(v2 * rl, axis=1, keepdims=True) * v2, rl)
        nxt /= np.maximum(np.linalg.norm(nxt, axis=1, keepdims=True), 1e-12)
        nrm[:, i + 1] = np.where(moving, nxt, nrm[:, i])
    return nrm, np.cross(tan, nrm)


def sweep_chains(paths: list[np.ndarray], radii: list[np.ndarray], sides: int = 6,
                 min_radius_m: float = MIN_STEM_RADIUS_M, label: int = STEM) -> LabeledMesh:
    """Tubes along many polylines in one vectorised sweep: paths[i] (P_i,3), radii[i] (P_i,) m
    (clamped to `min_radius_m`). Open-ended (ends of twigs are about one pixel). Each tube is its
    own organ (organ i = path i), all faces get `label`; add it with `MeshBuilder.add_mesh`."""
    B = len(paths)
    if B == 0:
        return LabeledMesh(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0))
    lens = np.array([len(q) for q in paths])
    P = int(lens.max())
    pad = np.empty((B, P, 3))
    rad = np.empty((B, P))
    for i, (q, r) in enumerate(zip(paths, radii)):
        k = len(q)
        pad[i, :k], pad[i, k:] = q, q[-1]
        rr = np.broadcast_to(np.asarray(r, dtype=np.float64), (k,))
        rad[i, :k], rad[i, k:] = rr, rr[-1]
    rad = np.maximum(rad, min_radius_m)
    nrm, bin_ = batched_frames(pad, lens)
    ang = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    ring = (np.cos(ang)[None, None, :, None] * nrm[:, :, None, :]
            + np.sin(ang)[None, None, :, None] * bin_[:, :, None, :])
    verts = pad[:, :, None, :] + rad[:, :, None, None] * ring  # (B,P,sides,3)
    keep_pt = np.arange(P)[None, :] < lens[:, None]
    remap = np.cumsum(np.repeat(keep_pt.reshape(-1), sides)) - 1
    i = np.arange(P - 1)[:, None]
    j = np.arange(sides)[None, :]
    a, b = i * sides + j, i * sides + (j + 1) % sides
    c, dd = a + sides, b + sides
    tri = np.concatenate([np.stack([a, b, dd], -1).reshape(-1, 3),
                          np.stack([a, dd, c], -1).reshape(-1, 3)])  # faces of one padded tube
    seg_of_tri = np.concatenate([np.repeat(np.arange(P - 1), sides)] * 2)
    faces = tri[None] + (np.arange(B) * P * sides)[:, None, None]
    fkeep = seg_of_tri[None, :] < (lens[:, None] - 1)
    organ = np.broadcast_to(np.arange(B)[:, None], fkeep.shape)
    faces, organ = faces[fkeep], organ[fkeep]
    return LabeledMesh(verts.reshape(-1, 3)[np.repeat(keep_pt.reshape(-1), sides)], remap[faces],
                       np.full(len(faces), label), organ)


def chain_geometry(skeleton: Skeleton, radii: np.ndarray, chains: list[Chain] | None = None
                   ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Polylines and radii per chain, ready for `sweep_chains`. A lateral's first point (its
    parent's node) takes the lateral's own radius so laterals do not start fat."""
    chains = skeleton.chains() if chains is None else chains
    paths, rads = [], []
    for ch in chains:
        paths.append(skeleton.positions[ch.nodes])
        r = radii[ch.nodes].copy()
        if skeleton.parents[ch.nodes[0]] >= 0 or ch.order > 0:
            r[0] = r[1]
        rads.append(r)
    return paths, rads


def frames_from_dirs(forward: np.ndarray, up_hint: np.ndarray) -> np.ndarray:
    """Rotations (N,3,3) with columns x = forward, z ⟂ x nearest to `up_hint` (N,3) or (3,),
    y = z × x: `transforms.frame_from_dir` vectorised, for placing thousands of organs."""
    x = np.asarray(forward, dtype=np.float64).reshape(-1, 3)
    x = x / np.maximum(np.linalg.norm(x, axis=1, keepdims=True), 1e-12)
    up = np.broadcast_to(np.asarray(up_hint, dtype=np.float64), x.shape)
    z = up - np.sum(up * x, axis=1, keepdims=True) * x
    bad = np.linalg.norm(z, axis=1) < 1e-6
    if bad.any():
        alt = np.where(np.abs(x[bad, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
        z[bad] = alt - np.sum(alt * x[bad], axis=1, keepdims=True) * x[bad]
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=2)
