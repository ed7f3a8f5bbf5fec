"""Pose error functions with bop_toolkit's definitions and signatures, vectorised over symmetries and pose pairs.

All functions are unit-agnostic: distances come out in the unit of ``t`` and
``pts`` (which must agree), rotation errors in degrees. ``syms`` is the
(S, 4, 4) output of :func:`evaluate.symmetry.symmetry_transforms` (a BOP list of
``{"R", "t"}`` dicts is accepted too); a symmetry ``S`` acts on the ground
truth, ``R_gt @ S_R`` and ``R_gt @ S_t + t_gt``, as in bop_toolkit.
"""

import numpy as np
from scipy.spatial import ConvexHull, QhullError, cKDTree

from evaluate import _checks

# Number of hull points whose distances bound MSSD from below before the exact pass.
_N_ANCHORS = 32
# Points per temporary (n, 3) float64 array in the chunked passes: about 12 MB.
_CHUNK = 1 << 19


def _pose(R, t, name):
    return _checks.rotations(R, f"R_{name}"), _checks.translations(t, f"t_{name}")


def _pairs(R_est, t_est, R_gt, t_gt):
    R_est, t_est = _checks.poses(R_est, t_est, "est")
    R_gt, t_gt = _checks.poses(R_gt, t_gt, "gt")
    if len(R_est) != len(R_gt):
        raise ValueError(f"R_est and R_gt must hold the same number of pairs; got {len(R_est)} and {len(R_gt)}")
    return R_est, t_est, R_gt, t_gt


def _deg_from_trace(trace):
    """Rotation angle [deg] of rotations with the given traces; clipped against rounding."""
    return np.degrees(np.arccos(np.clip(0.5 * (trace - 1.0), -1.0, 1.0)))


def _transform(pts, R, t):
    """(..., n, 3) points ``R @ p + t`` for (n, 3) ``pts``, (..., 3, 3) ``R`` and (..., 3) ``t``."""
    if R.ndim == 2:
        return pts @ R.T + t
    # One (n, 3) x (3, 3b) product for the whole stack; numpy's stacked matmul is much slower.
    lead = R.shape[:-2]
    out = pts @ np.moveaxis(R.reshape(-1, 3, 3), 2, 0).reshape(3, -1)
    return np.moveaxis(out.reshape(len(pts), -1, 3), 0, 1).reshape(*lead, len(pts), 3) + t[..., None, :]


def _norm(x):
    """Euclidean norm over the last axis (einsum: faster than np.linalg.norm on big stacks)."""
    return np.sqrt(np.einsum("...i,...i->...", x, x))


def re(R_est, R_gt):
    """Rotational error.

    Parameters
    ----------
    R_est, R_gt : (3, 3) float
        Estimated and ground-truth rotation matrices.

    Returns
    -------
    float
        ``arccos((trace(R_est @ R_gt.T) - 1) / 2)`` in degrees, in [0, 180]; as in
        bop_toolkit, rounding near 0 and 180 is about 1e-6 degrees.
    """
    R_est = _checks.rotations(R_est, "R_est")
    R_gt = _checks.rotations(R_gt, "R_gt")
    return float(_deg_from_trace(np.trace(R_est @ R_gt.T)))


def te(t_est, t_gt):
    """Translational error.

    Parameters
    ----------
    t_est, t_gt : (3,) or (3, 1) float
        Estimated and ground-truth translations.

    Returns
    -------
    float
        ``||t_est - t_gt||`` in the unit of ``t``.
    """
    t_est = _checks.translations(t_est, "t_est")
    t_gt = _checks.translations(t_gt, "t_gt")
    return float(np.linalg.norm(t_gt - t_est))


def add(R_est, t_est, R_gt, t_gt, pts):
    """Average Distance of model points (ADD, Hinterstoisser et al. 2012).

    Parameters
    ----------
    R_est, R_gt : (3, 3) float
        Rotations.
    t_est, t_gt : (3,) or (3, 1) float
        Translations.
    pts : (n, 3) float
        Model points.

    Returns
    -------
    float
        Mean over model points of the distance between the estimate-posed and the
        GT-posed point, in the unit of ``t``.
    """
    R_est, t_est = _pose(R_est, t_est, "est")
    R_gt, t_gt = _pose(R_gt, t_gt, "gt")
    pts = _checks.points(pts)
    return float(np.linalg.norm(_transform(pts, R_est, t_est) - _transform(pts, R_gt, t_gt), axis=1).mean())


def adi(R_est, t_est, R_gt, t_gt, pts):
    """Average Distance for objects with Indistinguishable views (ADI / ADD-S).

    Parameters
    ----------
    R_est, R_gt : (3, 3) float
        Rotations.
    t_est, t_gt : (3,) or (3, 1) float
        Translations.
    pts : (n, 3) float
        Model points.

    Returns
    -------
    float
        Mean over model points of the distance from the GT-posed point to the
        nearest estimate-posed point, in the unit of ``t``.
    """
    R_est, t_est = _pose(R_est, t_est, "est")
    R_gt, t_gt = _pose(R_gt, t_gt, "gt")
    pts = _checks.points(pts)
    dist, _ = cKDTree(_transform(pts, R_est, t_est)).query(_transform(pts, R_gt, t_gt), k=1)
    return float(dist.mean())


def re_te_sym_batch(R_est, t_est, R_gt, t_gt, syms, centre=None):
    """Symmetry-aware rotation and translation errors of many pose pairs at once.

    For each pair, the symmetry ``S`` minimising ``re(R_est, R_gt @ S_R)`` is chosen
    (the first one on ties); ``te`` is the distance between the model point ``centre``
    posed by the estimate and by the ground truth under that same ``S``.

    Parameters
    ----------
    R_est, R_gt : (n, 3, 3) float
        Rotations of the n pairs.
    t_est, t_gt : (n, 3) or (n, 3, 1) float
        Translations of the n pairs.
    syms : (S, 4, 4) float
        Symmetry transforms.
    centre : (3,) float, optional
        Model point at which ``te`` is measured, unit of ``t``: the model's centre
        (:func:`evaluate.centre.surface_centroid`) makes ``te`` independent of where the mesh's origin
        lies. Default the origin: ``te`` against ``R_gt @ S_t + t_gt`` (bop_toolkit's).

    Returns
    -------
    re : (n,) float
        Rotation errors [deg].
    te : (n,) float
        ``||(R_est c + t_est) - (R_gt (S_R c + S_t) + t_gt)||``, unit of ``t``.
    """
    R_est, t_est, R_gt, t_gt = _pairs(R_est, t_est, R_gt, t_gt)
    syms = _checks.symmetries(syms)
    c = np.zeros(3) if centre is None else _checks.translations(centre, "centre")
    # trace(R_est (R_gt S)^T) = <R_gt^T R_est, S>_F: one (n, 9) x (9, S) product for all pairs.
    rel = (np.swapaxes(R_gt, 1, 2) @ R_est).reshape(-1, 9)
    traces = rel @ syms[:, :3, :3].reshape(-1, 9).T
    best = np.argmax(traces, axis=1)
    rows = np.arange(len(best))
    c_gt = np.einsum("nij,nj->ni", R_gt, syms[best, :3, :3] @ c + syms[best, :3, 3]) + t_gt
    return _deg_from_trace(traces[rows, best]), np.linalg.norm(R_est @ c + t_est - c_gt, axis=1)


def re_te_sym(R_est, t_est, R_gt, t_gt, syms, centre=None):
    """Symmetry-aware rotation and translation error of one pose pair (the thesis' pair).

    Parameters
    ----------
    R_est, R_gt : (3, 3) float
        Rotations.
    t_est, t_gt : (3,) or (3, 1) float
        Translations.
    syms : (S, 4, 4) float
        Symmetry transforms.
    centre : (3,) float, optional
        Model point at which ``te`` is measured (:func:`re_te_sym_batch`); default the origin.

    Returns
    -------
    (float, float)
        ``re`` [deg] for the symmetry S minimising ``re(R_est, R_gt @ S_R)``, and ``te``
        between ``centre`` posed by the estimate and by ``R_gt S`` (unit of ``t``).
    """
    R_est, t_est = _pose(R_est, t_est, "est")
    R_gt, t_gt = _pose(R_gt, t_gt, "gt")
    r, t = re_te_sym_batch(R_est[None], t_est[None], R_gt[None], t_gt[None], syms, centre)
    return float(r[0]), float(t[0])


def hull_points(pts):
    """The vertices of the convex hull of ``pts``, or all of ``pts`` if the hull is degenerate.

    The distance between two rigidly posed copies of a point is a convex function of
    the point, so its maximum over ``pts`` is reached on a hull vertex: MSSD over
    the hull vertices equals MSSD over all points.

    Parameters
    ----------
    pts : (n, 3) float
        Model points.

    Returns
    -------
    (m, 3) float
        m <= n points.
    """
    pts = _checks.points(pts)
    try:
        return pts[ConvexHull(pts).vertices]
    except QhullError:  # Fewer than 4 points, or all coplanar.
        return pts


def _anchor_indices(pts, n):
    """Indices of ``n`` spread-out points: farthest-point sampling from the point farthest from the centroid."""
    idx = [int(np.argmax(np.sum((pts - pts.mean(axis=0)) ** 2, axis=1)))]
    gap = np.sum((pts - pts[idx[0]]) ** 2, axis=1)
    for _ in range(min(n, len(pts)) - 1):
        idx.append(int(np.argmax(gap)))
        gap = np.minimum(gap, np.sum((pts - pts[idx[-1]]) ** 2, axis=1))
    return np.array(idx)


def _sym_max_dist(pts, R_est, t_est, R_gt, t_gt, syms, pair, sym, place=_transform):
    """MSSD's (or MSPD's) inner term for pair ``pair[i]`` under symmetry ``sym[i]``, as bop_toolkit; (n,).

    max over ``pts`` of |place(p; R_est, t_est) - place(p; R_gt S_R, R_gt S_t + t_gt)|, ``place(pts, R, t)``
    the posed points (MSSD, the unit of ``t``) or their projections (MSPD, px).
    """
    out = np.empty(len(pair))
    step = max(1, _CHUNK // len(pts))
    for a in range(0, len(pair), step):
        p, s = pair[a:a + step], sym[a:a + step]
        R_sym = R_gt[p] @ syms[s, :3, :3]
        t_sym = np.einsum("nij,nj->ni", R_gt[p], syms[s, :3, 3]) + t_gt[p]
        diff = place(pts, R_est[p], t_est[p]) - place(pts, R_sym, t_sym)
        out[a:a + step] = np.max(_norm(diff), axis=1)
    return out


def _min_over_symmetries(bound, exact, max_error):
    """Minimum over symmetries of an error known from below, computed exactly only where it can matter.

    Parameters
    ----------
    bound : (p, S) float
        Lower bound of the error of each pair under each symmetry.
    exact : callable
        ``exact(pair, sym)`` -> (n,) float: the error of pair ``pair[i]`` under symmetry ``sym[i]``.
    max_error : float
        Values at or above it are not needed.

    Returns
    -------
    (p,) float
        ``min_S error``, or inf where that is >= ``max_error``.
    """
    # The exact value at each pair's most promising symmetry, then at every symmetry whose
    # bound is below both that value and max_error.
    rows = np.arange(len(bound))
    first = np.argmin(bound, axis=1)
    best = np.full(len(bound), np.inf)
    live = bound[rows, first] < max_error
    best[live] = exact(rows[live], first[live])
    cand = bound < np.minimum(best, max_error)[:, None]
    cand[rows, first] = False
    pi, si = np.nonzero(cand)
    if pi.size:
        np.minimum.at(best, pi, exact(pi, si))
    return np.where(best < max_error, best, np.inf)


def mssd_batch(R_est, t_est, R_gt, t_gt, pts, syms, max_error=np.inf):
    """Maximum Symmetry-aware Surface Distance of many pose pairs at once.

    Exact (the bop_toolkit value, to rounding) but much faster than trying every
    symmetry on every point: the maximum is taken over hull vertices only
    (:func:`hull_points`), a few spread-out anchor points bound it from below for
    every symmetry, and only symmetries whose bound beats the best exact value found
    so far are evaluated on all points.

    Parameters
    ----------
    R_est, R_gt : (n, 3, 3) float
        Rotations of the n pairs.
    t_est, t_gt : (n, 3) or (n, 3, 1) float
        Translations of the n pairs.
    pts : (m, 3) float
        Model points.
    syms : (S, 4, 4) float
        Symmetry transforms.
    max_error : float
        Errors at or above this value are returned as ``inf`` without being computed
        exactly (a large saving for pairs that are far apart). Default: no limit.

    Returns
    -------
    (n,) float
        ``min_S max_p ||(R_est p + t_est) - (R_gt (S_R p + S_t) + t_gt)||`` in the unit of
        ``t``, or inf where that is >= ``max_error``.
    """
    R_est, t_est, R_gt, t_gt = _pairs(R_est, t_est, R_gt, t_gt)
    syms = _checks.symmetries(syms)
    hull = hull_points(pts)
    max_error = float(_checks.array(max_error, "max_error"))
    if np.isnan(max_error) or max_error <= 0:
        raise ValueError(f"max_error must be > 0 (inf for no limit); got {max_error}")
    n = len(R_est)
    out = np.full(n, np.inf)
    if n == 0:
        return out

    # A pair whose posed centroids are far apart needs no symmetry at all: the max over
    # points is at least the norm of the mean point difference. sv bounds how much a
    # (nearly orthonormal) R_gt can stretch or shrink a vector.
    sv = np.linalg.svd(R_gt, compute_uv=False)
    centre = hull.mean(axis=0)
    drift = np.linalg.norm(syms[:, :3, :3] @ centre + syms[:, :3, 3] - centre, axis=1).max()
    gap = np.linalg.norm(R_est @ centre + t_est - (R_gt @ centre + t_gt), axis=1)
    todo = np.flatnonzero(gap - sv[:, 0] * drift < max_error)

    anchors = hull[_anchor_indices(hull, _N_ANCHORS)]
    sym_anchors = _transform(anchors, syms[:, :3, :3], syms[:, :3, 3])  # (S, A, 3), model frame
    sym_sq = np.einsum("saj,saj->as", sym_anchors, sym_anchors)  # (A, S)
    sq_scale = sym_sq.max()
    step = max(1, _CHUNK // sym_anchors[..., 0].size)
    for a in range(0, len(todo), step):
        pairs = todo[a:a + step]
        # Lower bound for every symmetry from the anchors alone, in the GT's model frame:
        # x - R_gt y - t_gt = R_gt (u - y) with u = R_gt^-1 (x - t_gt).
        u = (_transform(anchors, R_est[pairs], t_est[pairs]) - t_gt[pairs, None]) @ np.linalg.inv(
            np.swapaxes(R_gt[pairs], 1, 2))
        # |u - y|^2 = |u|^2 + |y|^2 - 2 u.y, one (p, 3) x (3, S) product per anchor; the
        # margin keeps the rounding of that expansion from lifting the bound above the truth.
        sq = (np.einsum("paj,paj->ap", u, u)[:, :, None] + sym_sq[:, None, :]
              - 2.0 * (u.transpose(1, 0, 2) @ sym_anchors.transpose(1, 2, 0)))  # (A, p, S)
        margin = 1e-9 * (sq_scale + np.max(np.einsum("paj,paj->p", u, u)))
        bound = sv[pairs, 2, None] * np.sqrt(np.maximum(np.max(sq, axis=0) - margin, 0.0))  # (p, S)
        out[pairs] = _min_over_symmetries(
            bound, lambda p, s: _sym_max_dist(hull, R_est, t_est, R_gt, t_gt, syms, pairs[p], s), max_error)
    return out


def mssd(R_est, t_est, R_gt, t_gt, pts, syms):
    """Maximum Symmetry-aware Surface Distance (MSSD, BOP 2019).

    Parameters
    ----------
    R_est, R_gt : (3, 3) float
        Rotations.
    t_est, t_gt : (3,) or (3, 1) float
        Translations.
    pts : (n, 3) float
        Model points.
    syms : (S, 4, 4) float
        Symmetry transforms.

    Returns
    -------
    float
        Minimum over symmetries of the maximum distance between the estimate-posed
        and the symmetry-GT-posed model points, in the unit of ``t``.
    """
    R_est, t_est = _pose(R_est, t_est, "est")
    R_gt, t_gt = _pose(R_gt, t_gt, "gt")
    return float(mssd_batch(R_est[None], t_est[None], R_gt[None], t_gt[None], pts, syms)[0])


def _project(pts, K, R, t):
    """(..., n, 2) pixels of (n, 3) ``pts`` posed by (..., 3, 3) ``R`` and (..., 3) ``t``, projected by ``K``."""
    x = _transform(pts, K @ R, t @ K.T)
    return x[..., :2] / x[..., 2:]


def mspd_batch(R_est, t_est, R_gt, t_gt, K, pts, syms, max_error=np.inf):
    """Maximum Symmetry-aware Projection Distance of many pose pairs at once.

    Exact (the bop_toolkit value, to rounding): the projection distance is not convex in
    the point, so every point counts, but a few spread-out anchor points bound it from
    below for every symmetry and only symmetries whose bound beats the best exact value
    found so far are evaluated on all points.

    Parameters
    ----------
    R_est, R_gt : (n, 3, 3) float
        Rotations of the n pairs (model to camera).
    t_est, t_gt : (n, 3) or (n, 3, 1) float
        Translations of the n pairs, same unit as ``pts``.
    K : (3, 3) float
        Camera matrix [px].
    pts : (m, 3) float
        Model points (in front of the camera in both poses), e.g. the mesh vertices.
    syms : (S, 4, 4) float
        Symmetry transforms.
    max_error : float
        Errors at or above this value [px] are returned as ``inf`` without being computed
        exactly. Default: no limit.

    Returns
    -------
    (n,) float
        ``min_S max_p ||proj(R_est p + t_est) - proj(R_gt (S_R p + S_t) + t_gt)||`` [px], or
        inf where that is >= ``max_error``.
    """
    R_est, t_est, R_gt, t_gt = _pairs(R_est, t_est, R_gt, t_gt)
    K = _checks.intrinsics(K)
    pts = _checks.points(pts)
    syms = _checks.symmetries(syms)
    max_error = float(_checks.array(max_error, "max_error"))
    if np.isnan(max_error) or max_error <= 0:
        raise ValueError(f"max_error must be > 0 (inf for no limit); got {max_error}")
    out = np.full(len(R_est), np.inf)
    anchors = pts[_anchor_indices(pts, _N_ANCHORS)]
    step = max(1, _CHUNK // (len(syms) * len(anchors)))
    for a in range(0, len(R_est), step):
        pairs = np.arange(a, min(a + step, len(R_est)))
        R_sym = R_gt[pairs, None] @ syms[:, :3, :3]  # (p, S, 3, 3)
        t_sym = np.einsum("pij,sj->psi", R_gt[pairs], syms[:, :3, 3]) + t_gt[pairs, None]
        # The maximum over the anchors bounds the maximum over all points from below.
        gap = _project(anchors, K, R_est[pairs], t_est[pairs])[:, None] - _project(anchors, K, R_sym, t_sym)
        bound = np.max(_norm(gap), axis=2)  # (p, S)
        out[pairs] = _min_over_symmetries(
            bound, lambda p, s: _sym_max_dist(pts, R_est, t_est, R_gt, t_gt, syms, pairs[p], s,
                                              place=lambda q, R, t: _project(q, K, R, t)), max_error)
    return out


def mspd(R_est, t_est, R_gt, t_gt, K, pts, syms):
    """Maximum Symmetry-aware Projection Distance (MSPD, BOP 2019).

    Parameters
    ----------
    R_est, R_gt : (3, 3) float
        Rotations (model to camera).
    t_est, t_gt : (3,) or (3, 1) float
        Translations, same unit as ``pts``.
    K : (3, 3) float
        Camera matrix [px].
    pts : (n, 3) float
        Model points (in front of the camera in both poses).
    syms : (S, 4, 4) float
        Symmetry transforms.

    Returns
    -------
    float
        Minimum over symmetries of the maximum image distance [px] between the
        projections of the estimate-posed and the symmetry-GT-posed model points.
    """
    R_est, t_est = _pose(R_est, t_est, "est")
    R_gt, t_gt = _pose(R_gt, t_gt, "gt")
    return float(mspd_batch(R_est[None], t_est[None], R_gt[None], t_gt[None], K, pts, syms)[0])
