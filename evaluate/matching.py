"""Assigning pose hypotheses to ground-truth instances: the thesis cost, Hungarian and BOP greedy matching."""

import numpy as np
from scipy.optimize import linear_sum_assignment

from evaluate import _checks
from evaluate.nearest import mean_nearest


def _cap(cap):
    cap = float(_checks.array(cap, "cap"))
    if np.isnan(cap) or cap <= 0:
        raise ValueError(f"cap must be > 0 (inf for no cap); got {cap}")
    return cap


def cost_matrix(R_est, t_est, R_gt, t_gt, pts, cap=np.inf):
    """Thesis assignment cost (its Algorithm 6) of every hypothesis against every instance.

    The model points are posed by the estimate and by the ground truth; the cost is
    the mean, over the estimate-posed points, of the distance to the nearest
    GT-posed point (exact, :func:`evaluate.nearest.mean_nearest`). Costs are capped:
    entries >= ``cap`` are returned as ``cap``, and pairs stop once they provably reach it.

    Parameters
    ----------
    R_est : (h, 3, 3) float
        Hypothesis rotations.
    t_est : (h, 3) float
        Hypothesis translations.
    R_gt : (k, 3, 3) float
        Ground-truth rotations.
    t_gt : (k, 3) float
        Ground-truth translations.
    pts : (m, 3) float
        Model points, same unit as ``t``.
    cap : float
        Largest cost reported (inf: no cap).

    Returns
    -------
    (h, k) float
        ``min(cost, cap)``, in the unit of ``t``.
    """
    R_est, t_est = _checks.poses(R_est, t_est, "est")
    R_gt, t_gt = _checks.poses(R_gt, t_gt, "gt")
    pts = _checks.points(pts)
    cap = _cap(cap)
    cost = np.full((len(R_est), len(R_gt)), cap)
    if cost.size == 0:
        return cost
    # The GT points lie in a ball around their centroid: pairs whose posed centroids are farther
    # apart than the cap plus its radius cost at least the cap. sv bounds how much a
    # (nearly orthonormal) R_gt can stretch distances.
    centre = pts.mean(axis=0)
    radius = np.linalg.norm(pts - centre, axis=1).max() * np.linalg.svd(R_gt, compute_uv=False)[:, 0]
    gap = np.linalg.norm((R_est @ centre + t_est)[:, None] - (R_gt @ centre + t_gt), axis=2) - radius  # (h, k)
    rows, cols = np.nonzero(gap < cap)
    cost[rows, cols] = mean_nearest(pts, R_est, t_est, rows, cols, R_gt, t_gt, cap, margin=np.ptp(pts, axis=0).max())
    return cost


def _cost(cost):
    cost = _checks.array(cost, "cost")
    if cost.ndim != 2 or np.isnan(cost).any():
        raise ValueError(f"cost must be an (h, k) array without NaN; got shape {cost.shape}")
    return cost


def match_hungarian(cost, cap=np.inf):
    """Minimum-total-cost one-to-one assignment (``scipy.optimize.linear_sum_assignment``).

    Entries are capped at ``cap`` before solving and assigned pairs with a cost
    >= ``cap`` are dropped, so a hypothesis without a true partner is left
    unmatched instead of being forced onto another object's instance.

    Parameters
    ----------
    cost : (h, k) float
        Cost of hypothesis i against instance j (e.g. :func:`cost_matrix`).
    cap : float
        Cost at and above which a pair is no match (inf: every pair may match).

    Returns
    -------
    (h,) int
        Instance index assigned to each hypothesis, -1 if none.
    """
    cost = np.minimum(_cost(cost), _cap(cap))
    if not np.isfinite(cost).all():
        raise ValueError("cost must be finite unless a finite cap is given")
    out = np.full(cost.shape[0], -1)
    rows, cols = linear_sum_assignment(cost)
    keep = cost[rows, cols] < cap
    out[rows[keep]] = cols[keep]
    return out


def match_greedy(errors, scores, threshold, valid=None):
    """BOP's greedy matching (bop_toolkit ``pose_matching.match_poses``).

    Hypotheses are visited by decreasing score (input order on ties); each takes the
    unmatched valid instance with the lowest error, if that error is < ``threshold``
    (the lowest instance index on ties).

    Parameters
    ----------
    errors : (h, k) float
        Error of hypothesis i against instance j (inf allowed).
    scores : (h,) float
        Hypothesis confidences.
    threshold : float
        Correctness threshold, in the unit of ``errors``.
    valid : (k,) bool, optional
        Instances that may be matched (BOP: visible enough); default all.

    Returns
    -------
    (h,) int
        Instance index matched to each hypothesis, -1 if none.
    """
    errors = _cost(errors)
    h, k = errors.shape
    scores = _checks.vector(scores, "scores", h)
    threshold = float(_checks.array(threshold, "threshold"))
    if np.isnan(threshold):
        raise ValueError("threshold must not be NaN")
    free = np.ones(k, bool) if valid is None else _checks.array(valid, "valid", bool).copy()
    if free.shape != (k,):
        raise ValueError(f"valid must have shape ({k},); got {free.shape}")
    out = np.full(h, -1)
    for i in np.argsort(-scores, kind="stable"):
        e = np.where(free, errors[i], np.inf)
        j = int(np.argmin(e)) if k else -1
        if j >= 0 and e[j] < threshold:
            out[i] = j
            free[j] = False
    return out
