"""Exact distances to the nearest model point for many posed copies of one point set: an octree of Voronoi candidates.

The thesis assignment cost (its Algorithm 6) needs, for every hypothesis-instance
pair within the cap, the distance from each of ~1000 hypothesis-posed model points
to the nearest ground-truth-posed one: millions of queries per scene against the
same small point set in different poses. A KD-tree per instance (scipy's cKDTree)
costs about 1 us per query, most of it for queries far from the surface, where the
search visits many nodes. Here the queries go into the model's frame and descend an
octree built once per object (tens of milliseconds, then kept), whose leaves list
the only model points whose Voronoi cells can meet the leaf (a few, near or far);
the distance itself is taken in the world frame, to the ground-truth-posed points.
The loops are data-dependent (a descent, a short scan, an early exit once the mean
provably reaches the cap), which numpy cannot vectorise; numba compiles them once
(cached on disk).

Exactness. A point ``p`` is dropped from a cell only if a reference point ``q``
is provably nearer to every location of the cell. Ground-truth rotations may be
off a rotation by the validation tolerance (1e-4, :data:`evaluate._checks.ROTATION_ATOL`),
so distances in the model frame may differ from world distances by a factor
within ``1 / RHO .. RHO``; the test keeps every ``p`` that could be nearest under
that distortion. The result equals a brute-force search up to the rounding of the
distances' sum.
"""

import functools

import numpy as np
from numba import njit

# A node is split while it lists more than LEAF candidates and, once its list is shorter than SHORT,
# its last split shortened it to at most SHRINK of its parent's: near a Voronoi vertex or a medial
# surface (a bore's axis, the middle of a plate) many cells meet and splitting never shortens the lists.
# MAX_NODES bounds the memory (40 bytes a node) whatever the points.
LEAF = 16
SHORT = 64
SHRINK = 0.8
MAX_DEPTH = 12
MAX_NODES = 1 << 20
# Queries start at a dense grid of the nodes at this depth (32^3 cells), skipping the first descents.
TOP_DEPTH = 5
# Reference points per cell for the candidate test: more give shorter lists at a longer build.
N_REFERENCES = 4
# Bound on how much a ground-truth rotation within the validation tolerance distorts distances.
RHO = 1.001


@njit(cache=True)
def _split(pts, lo, size, start, cand, rho):
    """The eight children's candidate lists of each node: ``(start (8n + 1,), cand)``."""
    half = 0.5 * size
    slack = rho * rho - 1.0
    eps = 1e-9 * size * size
    n = len(lo)
    out_start = np.empty(8 * n + 1, np.int64)
    out = np.empty(8 * len(cand), np.int32)
    refs = np.empty(N_REFERENCES, np.int64)
    ref_d = np.empty(N_REFERENCES)
    pos = 0
    for i in range(n):
        for c in range(8):
            clo0 = lo[i, 0] + half * ((c >> 2) & 1)
            clo1 = lo[i, 1] + half * ((c >> 1) & 1)
            clo2 = lo[i, 2] + half * (c & 1)
            m0, m1, m2 = clo0 + 0.5 * half, clo1 + 0.5 * half, clo2 + 0.5 * half
            # The parent's candidates nearest the child's centre serve as references.
            n_ref = 0
            for s in range(start[i], start[i + 1]):
                p = cand[s]
                d = (pts[p, 0] - m0) ** 2 + (pts[p, 1] - m1) ** 2 + (pts[p, 2] - m2) ** 2
                if n_ref < N_REFERENCES:
                    refs[n_ref], ref_d[n_ref] = p, d
                    n_ref += 1
                else:
                    worst = 0
                    for r in range(1, N_REFERENCES):
                        if ref_d[r] > ref_d[worst]:
                            worst = r
                    if d < ref_d[worst]:
                        refs[worst], ref_d[worst] = p, d
            out_start[8 * i + c] = pos
            for s in range(start[i], start[i + 1]):
                p = cand[s]
                p0, p1, p2 = pts[p, 0] - m0, pts[p, 1] - m1, pts[p, 2] - m2
                keep = True
                for r in range(n_ref):
                    q = refs[r]
                    if q == p:
                        continue
                    q0, q1, q2 = pts[q, 0] - m0, pts[q, 1] - m1, pts[q, 2] - m2
                    # |x - p|^2 - |x - q|^2 is linear in x; its minimum over the cell is at a corner.
                    a0, a1, a2 = p0 - q0, p1 - q1, p2 - q2
                    v = (p0 * p0 + p1 * p1 + p2 * p2) - (q0 * q0 + q1 * q1 + q2 * q2) \
                        - half * (abs(a0) + abs(a1) + abs(a2))
                    far = (abs(q0) + 0.5 * half) ** 2 + (abs(q1) + 0.5 * half) ** 2 + (abs(q2) + 0.5 * half) ** 2
                    if v > slack * far + eps:
                        keep = False
                        break
                if keep:
                    out[pos] = p
                    pos += 1
    out_start[8 * n] = pos
    return out_start, out[:pos]


_OCTANTS = np.array([[(c >> 2) & 1, (c >> 1) & 1, c & 1] for c in range(8)])


def voronoi_octree(pts, margin):
    """An octree over a cube around ``pts`` whose leaves list the points that can be nearest inside them.

    Parameters
    ----------
    pts : (m, 3) float
        The points.
    margin : float
        How far beyond the points' bounding box the cube reaches (queries outside it
        are answered by a full scan).

    Returns
    -------
    tuple
        ``(lo (3,) float, size float, top (2^TOP_DEPTH,) * 3 int32, child (n, 8) int32,
        start (n + 1,) int64, cand int32)``: the cube's lowest corner and edge, the node
        covering each cell of a grid at depth TOP_DEPTH (where queries start), each
        node's children (-1 for a leaf; child ``4 * bx + 2 * by + bz`` is the upper half
        along the axes whose bit is set), and the leaves' candidate lists
        ``cand[start[i]:start[i + 1]]`` (empty for inner nodes).
    """
    pts = np.ascontiguousarray(pts, dtype=np.float64)
    lo = pts.min(axis=0) - margin
    size = float(np.ptp(pts, axis=0).max() + 2 * margin) * (1 + 1e-9) + 1e-9
    # Breadth first: each level's nodes are numbered after the previous level's.
    level_lo, level_start, level_cand = lo[None], np.array([0, len(pts)]), np.arange(len(pts), dtype=np.int32)
    parent_counts = np.array([np.inf])
    children, leaf_counts, leaf_cands = [], [], []
    first = 1
    for depth in range(MAX_DEPTH + 1):
        counts = np.diff(level_start)
        split = (counts > LEAF) & ((counts > SHORT) | (counts <= SHRINK * parent_counts)) & (depth < MAX_DEPTH)
        if first + 8 * split.sum() > MAX_NODES:
            split[:] = False
        child = np.full((len(counts), 8), -1, np.int32)
        child[split] = first + np.arange(8 * split.sum(), dtype=np.int32).reshape(-1, 8)
        children.append(child)
        in_split = np.repeat(split, counts)
        leaf_counts.append(np.where(split, 0, counts))
        leaf_cands.append(level_cand[~in_split])
        if not split.any():
            break
        sub_start = np.r_[0, np.cumsum(counts[split])]
        level_start, level_cand = _split(pts, level_lo[split], size / 2 ** depth, sub_start, level_cand[in_split], RHO)
        parent_counts = np.repeat(counts[split], 8)
        level_lo = (level_lo[split][:, None] + _OCTANTS * (size / 2 ** (depth + 1))).reshape(-1, 3)
        first += 8 * split.sum()
    child = np.concatenate(children)
    cells = np.indices((2 ** TOP_DEPTH,) * 3).reshape(3, -1).T
    top = np.zeros(len(cells), np.int32)
    for depth in range(TOP_DEPTH):
        inner = child[top, 0] >= 0
        octant = ((cells >> (TOP_DEPTH - 1 - depth)) & 1) @ [4, 2, 1]
        top[inner] = child[top[inner], octant[inner]]
    return (lo, size, top.reshape((2 ** TOP_DEPTH,) * 3), child,
            np.r_[0, np.cumsum(np.concatenate(leaf_counts))].astype(np.int64), np.concatenate(leaf_cands))


@functools.lru_cache(maxsize=8)
def _cached_octree(pts_bytes, margin):
    # Scoring asks for the same object's points scene after scene; the key is their content.
    return voronoi_octree(np.frombuffer(pts_bytes).reshape(-1, 3), margin)


@njit(cache=True)
def _pose(pts, R, t, out):
    """``out[j] = R @ pts[j] + t``: one rounding order for hypotheses and ground truths alike."""
    for j in range(len(pts)):
        for a in range(3):
            out[j, a] = R[a, 0] * pts[j, 0] + R[a, 1] * pts[j, 1] + R[a, 2] * pts[j, 2] + t[a]


@njit(cache=True)
def _posed(pts, R, t):
    """(k, m, 3) ``pts`` posed by each of the k poses."""
    out = np.empty((len(R), len(pts), 3))
    for k in range(len(R)):
        _pose(pts, R[k], t[k], out[k])
    return out


@njit(cache=True)
def _mean_nearest(pts, R_est, t_est, rows, cols, gt, inv_R, t_gt, sig_min, cap, box_lo, box_hi,
                  lo, size, top, child, start, cand):
    m, d = len(pts), top.shape[0]
    cell = size / d
    out = np.empty(len(rows))
    limit = m * cap
    est = np.empty((m, 3))
    local = np.empty((m, 3))
    bound = np.empty(m)
    posed = -1
    for q in range(len(rows)):
        i, k = rows[q], cols[q]
        if i != posed:  # pairs come hypothesis by hypothesis
            _pose(pts, R_est[i], t_est[i], est)
            posed = i
        A, t, G = inv_R[k], t_gt[k], gt[k]
        # Lower bounds first (the distance to the model's bounding box): a far pair stops here.
        remaining = 0.0
        for j in range(m):
            y0, y1, y2 = est[j, 0] - t[0], est[j, 1] - t[1], est[j, 2] - t[2]
            for a in range(3):
                local[j, a] = A[a, 0] * y0 + A[a, 1] * y1 + A[a, 2] * y2
            e = 0.0
            for a in range(3):
                e += max(box_lo[a] - local[j, a], local[j, a] - box_hi[a], 0.0) ** 2
            bound[j] = sig_min[k] * np.sqrt(e)
            remaining += bound[j]
        total = 0.0
        # Points inside the octree's cube, then the others by a full scan; each exact distance replaces
        # its bound, and the pair stops once the sum provably reaches the cap.
        for outside in (False, True):
            for j in range(m):
                if total + remaining >= limit:
                    break
                l0, l1, l2 = local[j, 0], local[j, 1], local[j, 2]
                c0, c1, c2 = (l0 - lo[0]) / cell, (l1 - lo[1]) / cell, (l2 - lo[2]) / cell
                inside = 0.0 <= c0 < d and 0.0 <= c1 < d and 0.0 <= c2 < d
                if inside == outside:
                    continue
                x0, x1, x2 = est[j, 0], est[j, 1], est[j, 2]
                best = np.inf
                if inside:
                    i0, i1, i2 = int(c0), int(c1), int(c2)
                    node, half = top[i0, i1, i2], 0.5 * cell
                    b0, b1, b2 = lo[0] + i0 * cell, lo[1] + i1 * cell, lo[2] + i2 * cell
                    while child[node, 0] >= 0:
                        c = 0
                        if l0 >= b0 + half:
                            c, b0 = 4, b0 + half
                        if l1 >= b1 + half:
                            c, b1 = c + 2, b1 + half
                        if l2 >= b2 + half:
                            c, b2 = c + 1, b2 + half
                        node, half = child[node, c], 0.5 * half
                    for s in range(start[node], start[node + 1]):
                        p = cand[s]
                        best = min(best, (x0 - G[p, 0]) ** 2 + (x1 - G[p, 1]) ** 2 + (x2 - G[p, 2]) ** 2)
                else:
                    for p in range(m):
                        best = min(best, (x0 - G[p, 0]) ** 2 + (x1 - G[p, 1]) ** 2 + (x2 - G[p, 2]) ** 2)
                total += np.sqrt(best)
                remaining -= bound[j]
        # Every bound replaced, ``remaining`` is rounding noise: the sum alone decides.
        out[q] = cap if total + max(remaining, 0.0) >= limit else min(total / m, cap)
    return out


def mean_nearest(pts, R_est, t_est, rows, cols, R_gt, t_gt, cap, margin):
    """Mean distance from hypothesis-posed model points to the nearest ground-truth-posed one, capped.

    Parameters
    ----------
    pts : (m, 3) float
        The model points.
    R_est : (h, 3, 3) float
    t_est : (h, 3) float
        The hypotheses' poses.
    rows, cols : (p,) int
        The pairs (hypothesis, instance) asked for, fastest with the pairs of a hypothesis together.
    R_gt : (k, 3, 3) float
    t_gt : (k, 3) float
        The ground-truth poses; rotations within :data:`RHO` of distorting distances.
    cap : float
        Means are reported up to this (inf: no cap); a pair stops once its sum reaches it.
    margin : float
        Reach of the octree beyond the model's bounding box (farther queries scan every point).

    Returns
    -------
    (p,) float
        ``min(mean_j min_i |(R_est p_j + t_est) - (R_gt p_i + t_gt)|, cap)`` per pair, in the
        unit of the points.
    """
    sv = np.linalg.svd(R_gt, compute_uv=False)
    if len(sv) and (sv[:, 0] / sv[:, 2]).max() > RHO:
        raise ValueError(f"R_gt must be rotations (distance distortion <= {RHO}); got {(sv[:, 0] / sv[:, 2]).max()}")
    if len(rows) == 0:
        return np.zeros(0)
    f64 = functools.partial(np.ascontiguousarray, dtype=np.float64)
    pts, R_gt, t_gt = f64(pts), f64(R_gt), f64(t_gt)
    tree = _cached_octree(pts.tobytes(), float(margin))
    return _mean_nearest(pts, f64(R_est), f64(t_est), np.asarray(rows, np.int64), np.asarray(cols, np.int64),
                         _posed(pts, R_gt, t_gt), f64(np.linalg.inv(R_gt)), t_gt, f64(sv[:, 2]), float(cap),
                         pts.min(axis=0), pts.max(axis=0), *tree)
